//! A fully connected layer over the concatenation of several inputs, `linear(cat(parts, 1))`,
//! without the concatenation where no gradient is taken: one product per part over its own
//! rows of the weight, summed, `Σ_s parts_s · W[rows_s] + b`.
//!
//! The R2CNN head's fc1 reads the three pooled shapes of every RoI side by side (`[R, 256·49]`,
//! `[R, 256·33]` twice): concatenated, 300 RoIs make one 35 MB buffer that is copied once and,
//! above glibc's largest mmap threshold, arrives as 8,600 fresh pages each call — 0.025–0.028 s
//! of a 0.47 s inference (2 threads, Zen 3 EPYC, 2026-12-22), where the three products take
//! the time of the one (the weight's rows of one part are contiguous: a view, no copy).
//! On autodiff devices the layer keeps the concatenation: a product of a weight slice would
//! give the weight a gradient of its full size per part.

use burn::nn::Linear;
use burn::prelude::*;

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
    let [d_input, d_output] = weight.dims();
    assert_eq!(
        widths.iter().sum::<usize>(),
        d_input,
        "linear over a concatenation: the parts' widths {widths:?} do not add up to the layer's \
         {d_input} inputs"
    );
    let product = if parts.len() == 1 || parts[0].device().is_autodiff() {
        Tensor::cat(parts, 1).matmul(weight)
    } else {
        let mut row = 0;
        let mut sum: Option<Tensor<2>> = None;
        for (part, k) in parts.into_iter().zip(widths) {
            let rows_of_part = weight.clone().slice([row..row + k, 0..d_output]);
            row += k;
            let y = part.matmul(rows_of_part);
            sum = Some(match sum {
                None => y,
                Some(s) => s + y,
            });
        }
        sum.expect("at least one part")
    };
    match bias {
        Some(b) => product + b.unsqueeze(),
        None => product,
    }
}

#[cfg(test)]
mod tests {
    use burn::nn::LinearConfig;
    use burn::tensor::{Distribution, Tolerance};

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
