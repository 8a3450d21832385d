//! Inference latency of the default configuration (ResNet-50 C4, anchors (4, 8, 16, 32),
//! inclined NMS) on one 512x512 image: image tensor in → sorted grasps out.
//!
//! `cargo bench -p r2cnn-model --bench inference [-- RUNS]` prints the median, min and max
//! over RUNS timed runs (default 7) after 2 warm-up runs, with a per-stage breakdown of one
//! run, the backend and the thread count. Weights are random: latency does not depend on them
//! (except through the number of detections, which NMS bounds).

#[path = "../../r2cnn-ops/benches/common/mod.rs"]
mod common;

use burn::prelude::*;
use burn::tensor::TensorData;
use common::{median, runs_arg, sorted_times};
use r2cnn_model::{R2cnnConfig, StageTimes};

fn main() {
    let runs = runs_arg(7);
    let device = Device::flex();
    device.seed(0);
    let model = R2cnnConfig::new().init(&device);
    let v: Vec<f32> = (0..3 * 512 * 512)
        .map(|i| ((i % 977) as f32 / 977.0 - 0.5) * 2.0)
        .collect();
    let image = Tensor::<4>::from_data(TensorData::new(v, [1, 3, 512, 512]), &device);
    let threads = r2cnn_ops::backend::threads();
    let times = sorted_times(runs, || {
        std::hint::black_box(model.forward_infer(image.clone()));
    });
    // Per stage: medians over the timed runs of forward_infer_timed.
    let stages: Vec<StageTimes> = (0..runs)
        .map(|_| model.forward_infer_timed(image.clone()).1)
        .collect();
    let med = |f: fn(&StageTimes) -> f64| {
        let mut v: Vec<f64> = stages.iter().map(f).collect();
        v.sort_by(f64::total_cmp);
        median(&v)
    };
    println!("R2CNN inference, 1x3x512x512, ResNet-50 C4, backend flex, {threads} threads");
    println!(
        "  median {:.3} s   min {:.3} s   max {:.3} s   ({runs} runs, 2 warm-up)",
        median(&times),
        times[0],
        times[runs - 1]
    );
    let total = median(&times);
    println!("  per stage (medians):");
    for (name, f) in [
        (
            "backbone (ResNet-50 C4)",
            (|s: &StageTimes| s.backbone) as fn(&StageTimes) -> f64,
        ),
        ("RPN head + read-back", |s| s.rpn_head),
        ("proposal selection (host)", |s| s.proposals),
        ("RoIAlign x3 + fc head", |s| s.roi_heads),
        ("decode + inclined NMS", |s| s.decode_nms),
    ] {
        let t = med(f);
        println!("    {name:<28} {t:.3} s  {:>4.0} %", 100.0 * t / total);
    }

    // The backbone layer by layer (medians over RUNS runs each), the granularity of
    // scripts/pytorch-peer/stages.py.
    let b = &model.backbone;
    let stem = |x: Tensor<4>| {
        let x = b.bn1.forward_after_then(&b.conv1, x, r2cnn_ops::Then::Relu);
        r2cnn_ops::max_pool2d(x, [3, 3], [2, 2], [1, 1])
    };
    let blocks = |blocks: &[r2cnn_model::backbone::Block], mut x: Tensor<4>| {
        for blk in blocks {
            x = blk.forward(x);
        }
        x
    };
    let s = stem(image.clone());
    let l1 = blocks(&b.layer1, s.clone());
    let l2 = blocks(&b.layer2, l1.clone());
    println!("  backbone per layer (medians):");
    let layer = |name: &str, f: &dyn Fn() -> Tensor<4>| {
        let (t, _) = common::time(runs, || {
            std::hint::black_box(f());
        });
        println!("    {name:<28} {t:.3} s");
    };
    layer("stem (conv1, bn, relu, pool)", &|| stem(image.clone()));
    layer("layer1", &|| blocks(&b.layer1, s.clone()));
    layer("layer2", &|| blocks(&b.layer2, l1.clone()));
    layer("layer3", &|| blocks(&b.layer3, l2.clone()));
}
