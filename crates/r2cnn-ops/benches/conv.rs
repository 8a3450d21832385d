//! Burn's `conv2d` against [`r2cnn_ops::conv2d_columns`] (im2col by slices + one
//! matrix product) and [`r2cnn_ops::conv::tap_conv2d`] (the op with its own backward pass)
//! on the convolutions of ResNet-50 C4 and the RPN at 512 px, batch 1.
//!
//! `cargo bench -p r2cnn-ops --bench conv [-- RUNS]` prints, per layer shape, the median
//! of RUNS timed runs (default 7, after 2 warm-up runs) of the forward pass alone (conv2d and
//! the op) and of forward + backward (gradients of input and weight; all three), and the
//! ratios to conv2d.
//!
//! The op takes each shape's own kernel: Winograd F(4x4, 3x3) for the 3x3 stride-1 layers
//! (forward and input gradient), the shifted-tap products otherwise, the im2col columns of
//! `conv/narrow.rs` for the stem. `R2GRASP_WINOGRAD=off` (or `f2`) runs the same binary with
//! the tap products (or F(2x2, 3x3)) instead, for an A/B.

mod common;

use std::hint::black_box;

use burn::prelude::*;
use burn::tensor::module::conv2d;
use burn::tensor::ops::ConvOptions;
use burn::tensor::{Distribution, TensorData};
use common::{runs_arg, time};
use grasp_geom::rng::SplitMix64;
use r2cnn_ops::conv::tap_conv2d;
use r2cnn_ops::conv2d_columns;

fn main() {
    let runs = runs_arg(7);
    let threads = r2cnn_ops::backend::threads();
    println!("conv2d vs conv2d_columns, backend flex, {threads} threads, {runs} runs, batch 1");
    // (name, C_in, C_out, kernel, input side, stride, padding)
    let cases: [(&str, usize, usize, usize, usize, usize, usize); 9] = [
        ("stem 7x7 3->64 /2 @512", 3, 64, 7, 512, 2, 3),
        ("layer1 3x3 64->64 @128", 64, 64, 3, 128, 1, 1),
        ("layer1 1x1 256->64 @128", 256, 64, 1, 128, 1, 0),
        ("layer2 3x3 128->128 @64", 128, 128, 3, 64, 1, 1),
        ("layer2 1x1 512->128 @64", 512, 128, 1, 64, 1, 0),
        ("layer3 3x3 256->256 @32", 256, 256, 3, 32, 1, 1),
        ("layer3 1x1 1024->256 @32", 1024, 256, 1, 32, 1, 0),
        ("layer3 down 1x1 512->1024 /2 @64", 512, 1024, 1, 64, 2, 0),
        ("rpn 3x3 1024->1024 @32", 1024, 1024, 3, 32, 1, 1),
    ];
    let mut rng = SplitMix64::new(3);
    println!(
        "  {:<34} {:>9} {:>9} {:>6}   {:>9} {:>9} {:>6} {:>9} {:>6}",
        "layer", "fwd conv", "fwd op", "ratio", "f+b conv", "f+b cols", "ratio", "f+b op", "ratio"
    );
    for (name, c, o, k, side, stride, pad) in cases {
        let v: Vec<f32> = (0..c * side * side)
            .map(|_| rng.uniform(-1.0, 1.0) as f32)
            .collect();
        // 0: Burn's conv2d, 1: columns, 2: the op.
        let run = |train: bool, path: u8| {
            let device = if train {
                Device::flex().autodiff()
            } else {
                Device::flex()
            };
            let w = Tensor::<4>::random([o, c, k, k], Distribution::Normal(0.0, 0.05), &device);
            let b = Tensor::<1>::zeros([o], &device);
            time(runs, || {
                let mut x =
                    Tensor::<4>::from_data(TensorData::new(v.clone(), [1, c, side, side]), &device);
                let mut w = w.clone();
                if train {
                    x = x.require_grad();
                    w = w.require_grad();
                }
                let options = ConvOptions::new([stride; 2], [pad; 2], [1, 1], 1);
                let y = match path {
                    0 => conv2d(x.clone(), w.clone(), Some(b.clone()), options),
                    1 => {
                        conv2d_columns(x.clone(), w.clone(), Some(b.clone()), [stride; 2], [pad; 2])
                    }
                    _ => tap_conv2d(x.clone(), w.clone(), b.clone(), options),
                };
                if train {
                    let g = y.sum().backward();
                    black_box((x.grad(&g), w.grad(&g)));
                } else {
                    black_box(y.into_data());
                }
            })
        };
        let (fc, _) = run(false, 0);
        let (fm, _) = run(false, 2);
        let (tc, _) = run(true, 0);
        let (tm, _) = run(true, 1);
        let (to, _) = run(true, 2);
        println!(
            "  {name:<34} {fc:>9.4} {fm:>9.4} {:>6.2}   {tc:>9.4} {tm:>9.4} {:>6.2} {to:>9.4} {:>6.2}",
            fm / fc,
            tm / tc,
            to / tc
        );
    }
    println!("  (seconds, medians; ratios to conv2d)");
    // The matrix products underneath (flex's gemm), for comparison with other libraries'.
    let device = Device::flex();
    println!("  matmul [M,K]x[K,N]:");
    for [m, k, n] in [
        [1024usize, 9216, 1024],
        [256, 1024, 1024],
        [1024, 256, 1024],
        [256, 2304, 1024],
    ] {
        let a = Tensor::<2>::random([m, k], Distribution::Normal(0.0, 1.0), &device);
        let b = Tensor::<2>::random([k, n], Distribution::Normal(0.0, 1.0), &device);
        let (t, _) = time(runs, || {
            black_box(a.clone().matmul(b.clone()).into_data());
        });
        let gflops = 2.0 * (m * k * n) as f64 / t / 1e9;
        println!("    {m:>5} x {k:>5} x {n:>5}  {t:>9.4} s  {gflops:>6.1} GFLOP/s");
    }
}
