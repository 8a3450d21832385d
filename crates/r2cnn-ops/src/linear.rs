//! A fully connected layer over the concatenation of several inputs, `linear(cat(parts, 1))`,
//! without the concatenation where no gradient is taken: one product per part over its own
//! rows of the weight, summed, `Σ_s parts_s · W[rows_s] + b`.
//!
//! The R2CNN head's fc1 reads the three pooled shapes of every RoI side by side (`[R, 256·49]`,
//! `[R, 256·33]` twice): concatenated, 300 RoIs make one 35 MB buffer that is copied once and,
//! above glibc's largest mmap threshold, arrives as 8,600 fresh pages each call — 0.025–0.028 s
//! of a 0.47 s inference (2 threads, Zen 3 EPYC, 2026-12-22), where the three products take
//! the time of the one (the weight's rows of one part are contiguous: a view, no copy).
//! On flex the parts' products add into one output, split by its columns across threads
//! ([`Threads::Columns`]: fc1's 18 GFLOP in 0.105–0.107 s against 0.109–0.117 s for flex's
//! own matmul over the concatenation, same process, alternating); other backends sum Burn's
//! products. On autodiff devices the layer keeps the concatenation: a product of a weight
//! slice would give the weight a gradient of its full size per part.

use burn::backend::tensor::FloatTensor;
use burn::backend::{Dispatch, Flex};
use burn::nn::Linear;
use burn::prelude::*;

use super::extension::R2cnnOps;
use super::gemm::{Threads, View, matmul};
use super::{contiguous, f32s, f32s_mut, supported};

/// `linear.forward(Tensor::cat(parts, 1))`; outside autodiff devices computed part by part.
///
/// # Shapes
/// `parts[s]: [R, K_s]` with `Σ K_s` the layer's input width → `[R, d_output]`
///
/// # Panics
/// If `parts` is empty, the parts' row counts differ or their widths do not add up to the
/// layer's input width.
pub fn forward_cat(linear: &Linear, parts: Vec<Tensor<2>>) -> Tensor<2> {
    assert!(!parts.is_empty(), "linear over a concatenation: no parts");
    let rows = parts[0].dims()[0];
    let widths: Vec<usize> = parts
        .iter()
        .map(|p| {
            let [r, k] = p.dims();
            assert_eq!(
                r, rows,
                "linear over a concatenation: parts with different row counts"
            );
            k
        })
        .collect();
    // Weight before bias, as `Linear::forward` (lazily initialised parameters take their
    // values in the order of the `val()` calls).
    let weight = linear.weight.val();
    let bias = linear.bias.as_ref().map(|b| b.val());
    let d_input = weight.dims()[0];
    assert_eq!(
        widths.iter().sum::<usize>(),
        d_input,
        "linear over a concatenation: the parts' widths {widths:?} do not add up to the layer's \
         {d_input} inputs"
    );
    let product = if parts.len() == 1 || parts[0].device().is_autodiff() {
        Tensor::cat(parts, 1).matmul(weight)
    } else if supported(&parts[0]) {
        products_flex(parts, &widths, weight)
    } else {
        products(parts, &widths, weight)
    };
    match bias {
        Some(b) => product + b.unsqueeze(),
        None => product,
    }
}

/// `Σ_s parts_s · weight[rows_s]` in Burn's operations (any backend).
fn products(parts: Vec<Tensor<2>>, widths: &[usize], weight: Tensor<2>) -> Tensor<2> {
    let d_output = weight.dims()[1];
    let mut row = 0;
    let mut sum: Option<Tensor<2>> = None;
    for (part, &k) in parts.into_iter().zip(widths) {
        let rows_of_part = weight.clone().slice([row..row + k, 0..d_output]);
        row += k;
        let y = part.matmul(rows_of_part);
        sum = Some(match sum {
            None => y,
            Some(s) => s + y,
        });
    }
    sum.expect("at least one part")
}

/// [`products`] on flex: each part's product added into one output buffer, split by columns
/// across threads.
fn products_flex(parts: Vec<Tensor<2>>, widths: &[usize], weight: Tensor<2>) -> Tensor<2> {
    let (rows, d_output) = (parts[0].dims()[0], weight.dims()[1]);
    let mut sum = Tensor::<2>::zeros([rows, d_output], &parts[0].device()).into_dispatch();
    let weight = weight.into_dispatch();
    let mut row = 0;
    for (part, &k) in parts.into_iter().zip(widths) {
        sum =
            <Dispatch as R2cnnOps>::matmul_add_rows(sum, part.into_dispatch(), weight.clone(), row);
        row += k;
    }
    Tensor::from_dispatch(sum)
}

/// `acc + x · weight[first_row..first_row + K]` in `acc`'s buffer on flex: one product into
/// the output's columns, one column block per thread ([`Threads::Columns`]).
pub(super) fn matmul_add_rows_flex(
    acc: FloatTensor<Flex>,
    x: &FloatTensor<Flex>,
    weight: &FloatTensor<Flex>,
    first_row: usize,
) -> FloatTensor<Flex> {
    let dims = |t: &FloatTensor<Flex>| -> [usize; 2] {
        let d = burn::backend::TensorMetadata::shape(t).dims::<2>();
        [d[0], d[1]]
    };
    let ([r, n], [rx, k], [k_all, nw]) = (dims(&acc), dims(x), dims(weight));
    assert!(
        rx == r && nw == n && first_row + k <= k_all,
        "matmul_add_rows: [{r}, {n}] + [{rx}, {k}] x rows {first_row}..{} of [{k_all}, {nw}]",
        first_row + k
    );
    let x = contiguous(x.clone());
    let weight = contiguous(weight.clone());
    let mut acc = contiguous(acc);
    let out = f32s_mut(&mut acc);
    matmul(
        (out, View::rows(0, r, n, n)),
        (f32s(&x), View::rows(0, r, k, k)),
        (f32s(&weight), View::rows(first_row * n, k, n, n)),
        true,
        Threads::Columns,
    );
    acc
}

#[cfg(test)]
mod tests {
    use burn::nn::LinearConfig;
    use burn::tensor::{Distribution, TensorData, Tolerance};

    use super::*;

    fn parts(device: &Device, rows: usize, widths: &[usize]) -> Vec<Tensor<2>> {
        widths
            .iter()
            .map(|&k| Tensor::random([rows, k], Distribution::Normal(0.0, 1.0), device))
            .collect()
    }

    #[test]
    fn part_by_part_is_the_layer_over_the_concatenation() {
        // Reference: Burn's own `Linear::forward` on `Tensor::cat`, the head's previous code.
        let device = Device::flex();
        device.seed(3);
        let widths = [49 * 4, 33 * 4, 33 * 4];
        let linear = LinearConfig::new(widths.iter().sum(), 24).init(&device);
        for rows in [1, 7, 300] {
            let p = parts(&device, rows, &widths);
            let expected = linear.forward(Tensor::cat(p.clone(), 1));
            let got = forward_cat(&linear, p);
            got.into_data()
                .assert_approx_eq::<f32>(&expected.into_data(), Tolerance::absolute(1e-4));
        }
    }

    #[test]
    fn the_generic_path_and_the_flex_kernel_agree_with_one_product() {
        // Both ways of summing the parts against one product over the concatenation, on
        // integer-valued data (exact sums, so exact equality).
        let device = Device::flex();
        let widths = [3 * 49, 3 * 33, 3 * 33];
        let k: usize = widths.iter().sum();
        let ints = |n: usize, s: usize| -> Vec<f32> {
            (0..n).map(|v| ((v * s) % 7) as f32 - 3.0).collect()
        };
        let weight = Tensor::<2>::from_data(TensorData::new(ints(k * 300, 5), [k, 300]), &device);
        let parts: Vec<Tensor<2>> = widths
            .iter()
            .enumerate()
            .map(|(i, &w)| {
                Tensor::from_data(TensorData::new(ints(11 * w, 3 + i), [11, w]), &device)
            })
            .collect();
        let want = Tensor::cat(parts.clone(), 1)
            .matmul(weight.clone())
            .into_data();
        products(parts.clone(), &widths, weight.clone())
            .into_data()
            .assert_eq(&want, true);
        products_flex(parts, &widths, weight)
            .into_data()
            .assert_eq(&want, true);
    }

    #[test]
    fn without_bias_and_with_one_part() {
        let device = Device::flex();
        device.seed(4);
        let linear = LinearConfig::new(40, 8).with_bias(false).init(&device);
        let p = parts(&device, 5, &[13, 27]);
        let expected = linear.forward(Tensor::cat(p.clone(), 1));
        forward_cat(&linear, p)
            .into_data()
            .assert_approx_eq::<f32>(&expected.into_data(), Tolerance::absolute(1e-5));
        let one = parts(&device, 5, &[40]);
        let expected = linear.forward(one[0].clone());
        forward_cat(&linear, one)
            .into_data()
            .assert_eq(&expected.into_data(), true);
    }

    #[test]
    fn on_autodiff_the_concatenation_and_its_gradients_are_kept() {
        // The training path is the previous code exactly: the same values and gradients, bit
        // for bit, as `Linear::forward` on `Tensor::cat`.
        let device = Device::flex().autodiff();
        device.seed(5);
        let linear = LinearConfig::new(30, 6).init(&device);
        let p: Vec<Tensor<2>> = parts(&device, 4, &[10, 20])
            .into_iter()
            .map(|t| t.require_grad())
            .collect();
        let ours = forward_cat(&linear, p.clone());
        let theirs = linear.forward(Tensor::cat(p.clone(), 1));
        ours.clone()
            .into_data()
            .assert_eq(&theirs.clone().into_data(), true);
        let g_ours = ours.sum().backward();
        let g_theirs = theirs.sum().backward();
        for t in &p {
            t.grad(&g_ours)
                .expect("a gradient")
                .into_data()
                .assert_eq(&t.grad(&g_theirs).expect("a gradient").into_data(), true);
        }
        let weight = linear.weight.val();
        weight
            .grad(&g_ours)
            .expect("the weight's gradient")
            .into_data()
            .assert_eq(
                &weight.grad(&g_theirs).expect("a gradient").into_data(),
                true,
            );
    }

    #[test]
    #[should_panic(expected = "do not add up")]
    fn widths_that_do_not_add_up_are_refused() {
        let device = Device::flex();
        let linear = LinearConfig::new(30, 6).init(&device);
        let _ = forward_cat(&linear, parts(&device, 4, &[10, 10]));
    }
}
