//! RoIAlign of the RoI head (the three poolings 7x7, 3x11, 11x3, sampling ratio 2):
//! `RoiAlign::forward` (on flex the `roi_align` op; `FORWARD=products` takes the
//! separable matrix products of other backends instead) against the `grid_sample_2d`
//! formulation `RoiAlign::forward_grid_sample` they replaced, on the shapes the network uses.
//!
//! `cargo bench -p r2cnn-ops --bench roi_align [-- RUNS]` prints, per case, the median and
//! min of RUNS timed runs (default 9, after 2 warm-up runs) for both and the ratio
//! new / old. Cases:
//! - inference, ResNet-50 at 512 px: 300 proposals on a `[1, 256, 32, 32]` map (forward only);
//! - training, ResNet-50 at 512 px: 128 sampled RoIs, forward + backward;
//! - training, the small CPU setting (ResNet-18, 320 px, 64 channels): 32 RoIs, forward +
//!   backward.

mod common;

use std::hint::black_box;

use burn::prelude::*;
use burn::tensor::TensorData;
use common::{runs_arg, time};
use grasp_geom::AxisBox;
use grasp_geom::rng::SplitMix64;
use r2cnn_ops::RoiAlign;

const SHAPES: [[usize; 2]; 3] = [[7, 7], [3, 11], [11, 3]];

fn boxes(n: usize, image: f64, rng: &mut SplitMix64) -> Vec<AxisBox> {
    (0..n)
        .map(|_| {
            let (w, h) = (rng.uniform(16.0, 200.0), rng.uniform(16.0, 200.0));
            let (x, y) = (rng.uniform(0.0, image - w), rng.uniform(0.0, image - h));
            AxisBox::new(x, y, x + w, y + h)
        })
        .collect()
}

fn pool(features: &Tensor<4>, boxes: &[AxisBox], direct: bool) -> Tensor<2> {
    let parts: Vec<Tensor<2>> = SHAPES
        .iter()
        .map(|&[h, w]| {
            let align = RoiAlign {
                out_h: h,
                out_w: w,
                spatial_scale: 1.0 / 16.0,
                sampling_ratio: 2,
            };
            let out = if direct {
                align.forward_grid_sample(features.clone(), boxes)
            } else if std::env::var("FORWARD").as_deref() == Ok("products") {
                align.forward_products(features.clone(), boxes)
            } else {
                align.forward(features.clone(), boxes)
            };
            out.flatten::<2>(1, 3)
        })
        .collect();
    Tensor::cat(parts, 1)
}

fn main() {
    let runs = runs_arg(9);
    let threads = r2cnn_ops::backend::threads();
    println!(
        "RoIAlign x3 (7x7, 3x11, 11x3, sampling 2), backend flex, {threads} threads, {runs} runs"
    );
    println!(
        "  {:<44} {:>16} {:>16} {:>7}",
        "case", "forward (s)", "grid_sample (s)", "ratio"
    );
    let mut rng = SplitMix64::new(1);
    let cases: [(&str, usize, usize, f64, usize, bool); 3] = [
        (
            "inference R50 512: 300 boxes, [1,256,32,32]",
            256,
            32,
            512.0,
            300,
            false,
        ),
        (
            "train R50 512: 128 RoIs, fwd+bwd",
            256,
            32,
            512.0,
            128,
            true,
        ),
        (
            "train cpu-small 320: 32 RoIs, 64 ch, fwd+bwd",
            64,
            20,
            320.0,
            32,
            true,
        ),
    ];
    for (name, c, side, image, n, train) in cases {
        let device = if train {
            Device::flex().autodiff()
        } else {
            Device::flex()
        };
        let v: Vec<f32> = (0..c * side * side)
            .map(|_| rng.uniform(-1.0, 1.0) as f32)
            .collect();
        let b = boxes(n, image, &mut rng);
        let measure = |direct: bool| {
            time(runs, || {
                let f =
                    Tensor::<4>::from_data(TensorData::new(v.clone(), [1, c, side, side]), &device);
                if train {
                    let f = f.require_grad();
                    let grads = pool(&f, &b, direct).sum().backward();
                    black_box(f.grad(&grads));
                } else {
                    black_box(pool(&f, &b, direct).into_data());
                }
            })
        };
        let (new, new_min) = measure(false);
        let (old, old_min) = measure(true);
        println!(
            "  {name:<44} {:>8.4} ({:.4}) {:>8.4} ({:.4}) {:>7.3}",
            new,
            new_min,
            old,
            old_min,
            new / old
        );
    }
    println!("  (median (min); ratio = forward / grid_sample medians)");
}
