//! Augmentation throughput: the paper's training transform (crop 320, pad 50, shift, rotate,
//! resize 512) and the test-time centre crop, on 640x480 synthetic Cornell-format images.
//!
//! `cargo bench -p cornell-data --bench augment` prints images/s on 1 thread and on 2
//! threads (each thread augmenting its own share), median of 5 rounds.

use std::hint::black_box;
use std::time::Instant;

use cornell_data::ImageId;
use cornell_data::augment::{AugmentKey, TestTransform, TrainAugment};
use cornell_data::synth::{SynthConfig, render_scene};

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(|a, b| a.partial_cmp(b).unwrap());
    v[v.len() / 2]
}

fn main() {
    let cfg = SynthConfig {
        images: 8,
        seed: 1,
        poses_per_object: 2,
    };
    let scenes: Vec<_> = (0..cfg.images).map(|i| render_scene(&cfg, i)).collect();
    let aug = TrainAugment::default();
    let per_round = 64;
    let train = |thread: usize, n: usize| {
        for k in 0..n {
            let s = &scenes[k % scenes.len()];
            let key = AugmentKey {
                seed: 0,
                epoch: 0,
                image: ImageId(s.id.0),
                copy: thread * n + k,
            };
            black_box(
                aug.apply(key, &s.image, &s.positives, &s.negatives)
                    .unwrap(),
            );
        }
    };
    let rate = |threads: usize, f: &(dyn Fn(usize, usize) + Sync)| {
        median(
            (0..5)
                .map(|_| {
                    let t = Instant::now();
                    std::thread::scope(|sc| {
                        for th in 0..threads {
                            sc.spawn(move || f(th, per_round / threads));
                        }
                    });
                    per_round as f64 / t.elapsed().as_secs_f64()
                })
                .collect(),
        )
    };
    let test = |_: usize, n: usize| {
        for k in 0..n {
            let s = &scenes[k % scenes.len()];
            black_box(
                TestTransform::default()
                    .apply(&s.image, &s.positives, &s.negatives)
                    .unwrap(),
            );
        }
    };
    println!(
        "augmentation, 640x480 -> 512x512 RGB, {per_round} images a round, median of 5 rounds"
    );
    println!(
        "  train (crop+pad+shift+rotate+resize), 1 thread : {:>7.1} images/s",
        rate(1, &train)
    );
    println!(
        "  train (crop+pad+shift+rotate+resize), 2 threads: {:>7.1} images/s",
        rate(2, &train)
    );
    println!(
        "  test  (centre crop + resize),         1 thread : {:>7.1} images/s",
        rate(1, &test)
    );
}
