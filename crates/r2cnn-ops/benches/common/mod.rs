//! Timing helpers shared by the r2cnn-ops benches (`mod common;` in each) and r2cnn-model's
//! inference bench (through `#[path]`).
#![allow(dead_code)]

use std::time::Instant;

/// The number of timed runs: the first numeric command-line argument, else `default`
/// (`cargo bench` passes `--bench` too, which is skipped).
pub fn runs_arg(default: usize) -> usize {
    std::env::args()
        .skip(1)
        .find_map(|a| a.parse().ok())
        .unwrap_or(default)
}

/// Runs `f` twice untimed, then `runs` times timed; the times in seconds, sorted.
pub fn sorted_times(runs: usize, mut f: impl FnMut()) -> Vec<f64> {
    for _ in 0..2 {
        f();
    }
    let mut t: Vec<f64> = (0..runs)
        .map(|_| {
            let s = Instant::now();
            f();
            s.elapsed().as_secs_f64()
        })
        .collect();
    t.sort_by(f64::total_cmp);
    t
}

/// The median of sorted values (the upper middle one for an even count).
pub fn median(sorted: &[f64]) -> f64 {
    sorted[sorted.len() / 2]
}

/// `(median, min)` of [`sorted_times`].
pub fn time(runs: usize, f: impl FnMut()) -> (f64, f64) {
    let t = sorted_times(runs, f);
    (median(&t), t[0])
}
