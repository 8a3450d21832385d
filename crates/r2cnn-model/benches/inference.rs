//! Inference latency of the default configuration (ResNet-50 C4, anchors (4, 8, 16, 32),
//! inclined NMS) on one 512x512 image: image tensor in → sorted grasps out.
//!
//! `cargo bench -p r2cnn-model --bench inference [-- RUNS]` prints the median, min and max
//! over RUNS timed runs (default 7) after 2 warm-up runs, with a per-stage breakdown of one
//! run, the backend and the thread count. Weights are random: latency does not depend on them
//! (except through the number of detections, which NMS bounds).

use std::time::Instant;

use burn::prelude::*;
use burn::tensor::TensorData;
use r2cnn_model::{R2cnnConfig, StageTimes};

fn main() {
    let runs: usize = std::env::args()
        .skip(1)
        .find_map(|a| a.parse().ok())
        .unwrap_or(7);
    let device = Device::flex();
    device.seed(0);
    let model = R2cnnConfig::new().init(&device);
    let v: Vec<f32> = (0..3 * 512 * 512)
        .map(|i| ((i % 977) as f32 / 977.0 - 0.5) * 2.0)
        .collect();
    let image = Tensor::<4>::from_data(TensorData::new(v, [1, 3, 512, 512]), &device);
    let threads = r2cnn_model::backend::threads();
    for _ in 0..2 {
        model.forward_infer(image.clone());
    }
    let mut times: Vec<f64> = (0..runs)
        .map(|_| {
            let t = Instant::now();
            let dets = model.forward_infer(image.clone());
            std::hint::black_box(dets);
            t.elapsed().as_secs_f64()
        })
        .collect();
    times.sort_by(|a, b| a.partial_cmp(b).unwrap());
    // Per stage: medians over the timed runs of forward_infer_timed.
    let stages: Vec<StageTimes> = (0..runs)
        .map(|_| model.forward_infer_timed(image.clone()).1)
        .collect();
    let med = |f: fn(&StageTimes) -> f64| {
        let mut v: Vec<f64> = stages.iter().map(f).collect();
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    println!("R2CNN inference, 1x3x512x512, ResNet-50 C4, backend flex, {threads} threads");
    println!(
        "  median {:.3} s   min {:.3} s   max {:.3} s   ({runs} runs, 2 warm-up)",
        times[runs / 2],
        times[0],
        times[runs - 1]
    );
    let total = times[runs / 2];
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
}
