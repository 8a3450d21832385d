//! The sizes of one convolution, shared by the flex op ([`super::flex`]) and its kernel
//! ([`super::taps`]).

use burn::tensor::ops::ConvOptions;

/// Sizes of one convolution.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Geometry {
    pub c: usize,
    pub h: usize,
    pub w: usize,
    pub kh: usize,
    pub kw: usize,
    pub stride: [usize; 2],
    pub pad: [usize; 2],
    pub ho: usize,
    pub wo: usize,
}

impl Geometry {
    pub fn new(x: [usize; 4], weight: [usize; 4], options: &ConvOptions<2>) -> Self {
        let [_, c, h, w] = x;
        let [_, _, kh, kw] = weight;
        let stride = options.stride;
        let pad = options.padding_begin();
        Self {
            c,
            h,
            w,
            kh,
            kw,
            stride,
            pad,
            ho: (h + 2 * pad[0] - kh) / stride[0] + 1,
            wo: (w + 2 * pad[1] - kw) / stride[1] + 1,
        }
    }
}
