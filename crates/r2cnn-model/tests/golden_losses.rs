//! Golden losses: a seeded tiny input (ResNet-18, 128x128, two grasps) pins the five loss
//! components. This file holds ONE test on purpose: `device.seed` seeds a per-device global
//! stream that parallel tests in the same binary would consume in a racy order.

mod common;

use burn::prelude::*;
use common::{grasps, pattern_input, small_config};
use grasp_geom::rng::SplitMix64;

#[test]
fn losses_of_a_seeded_tiny_input_are_pinned() {
    let device = Device::flex().autodiff();
    device.seed(11);
    let model = small_config().init(&device);
    let losses = model.forward_train(pattern_input(&device), &[grasps()], &mut SplitMix64::new(0));
    let got = losses.values();
    println!("{got:?}");
    // Every component is finite and positive for this input.
    for (name, v) in &got {
        assert!(v.is_finite() && *v > 0.0, "{name} = {v}");
    }
    // Classification losses start near ln 2 (RPN: zero-init bias, std-0.01 weights;
    // RoI head: std-0.01 class weights) — an independent check on the log losses.
    assert!((got[0].1 - 2f64.ln()).abs() < 0.05, "rpn_cls {}", got[0].1);
    assert!((got[2].1 - 2f64.ln()).abs() < 0.05, "cls {}", got[2].1);
    // Pinned: recorded from this implementation (flex backend, Burn 0.22.1, seed 11);
    // a change here means the model, the targets or the sampling changed.
    let pinned = [
        ("rpn_cls", 0.692_433_24),
        ("rpn_reg", 0.010_960_883),
        ("cls", 0.699_384_1),
        ("hbox", 0.074_570_72),
        // Re-pinned (was 0.238_068_91) when the rotated coder moved to size deltas against
        // √(w_p·h_p); the other four terms did not move.
        ("rbox", 0.232_882_8),
    ];
    for ((name, v), (pname, p)) in got.iter().zip(pinned) {
        assert_eq!(*name, pname);
        assert!(
            (v - p).abs() <= 1e-4 * p.abs().max(1e-3),
            "{name}: {v} vs pinned {p}"
        );
    }
}
