//! Rotated IoU throughput: our direct clip against parry2d-f64's convex intersection.
//!
//! Run with `cargo bench -p grasp-geom --bench iou`. Prints pairs per second (median of 7
//! runs over the same 200k pseudo-random overlapping pairs) and the ratio.

#[path = "../tests/common/mod.rs"]
mod common;

use grasp_geom::{GraspRect, rotated_iou};
use std::hint::black_box;
use std::time::Instant;

fn pairs(n: usize) -> Vec<(GraspRect, GraspRect)> {
    // SplitMix64: a dependency-free, reproducible stream.
    let mut s: u64 = 0x5EED;
    let mut next = move || {
        s = s.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = s;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
    };
    (0..n)
        .map(|_| {
            let a = GraspRect::from_degrees(
                320.0 * next(),
                240.0 * next(),
                10.0 + 80.0 * next(),
                5.0 + 40.0 * next(),
                360.0 * next(),
            )
            .unwrap();
            let b = GraspRect::from_degrees(
                a.cx + 20.0 * (next() - 0.5),
                a.cy + 20.0 * (next() - 0.5),
                a.w,
                a.h,
                360.0 * next(),
            )
            .unwrap();
            (a, b)
        })
        .collect()
}

fn median_rate(ps: &[(GraspRect, GraspRect)], f: impl Fn(&GraspRect, &GraspRect) -> f64) -> f64 {
    let mut rates: Vec<f64> = (0..7)
        .map(|_| {
            let t = Instant::now();
            let mut acc = 0.0;
            for (a, b) in ps {
                acc += f(black_box(a), black_box(b));
            }
            black_box(acc);
            ps.len() as f64 / t.elapsed().as_secs_f64()
        })
        .collect();
    rates.sort_by(|a, b| a.partial_cmp(b).unwrap());
    rates[rates.len() / 2]
}

fn main() {
    let ps = pairs(200_000);
    let ours = median_rate(&ps, rotated_iou);
    let parry = median_rate(&ps, common::parry_iou);
    println!(
        "rotated IoU, 1 thread, {} overlapping pairs, median of 7",
        ps.len()
    );
    println!("  grasp-geom clip : {:>12.0} pairs/s", ours);
    println!("  parry2d-f64     : {:>12.0} pairs/s", parry);
    println!("  ratio ours/parry: {:.2}x", ours / parry);
}
