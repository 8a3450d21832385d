//! Rectangle-metric throughput: (prediction, ground truth) pairs scored per second under the
//! paper's protocol (exact polygons) and the rasterised variant, on the real Cornell sample's
//! labels when CORNELL_SAMPLE is set, else on the embedded synthetic data.
//!
//! `cargo bench -p eval --bench score`

use std::time::Instant;

use cornell_data::{GraspDataset, OpenOptions, embedded_dataset_dir};
use eval::predictions::{ImagePredictions, PredictedGrasp, Predictions};
use eval::runner::median;
use eval::score::{Protocol, Scope, score};

fn main() {
    let dir = std::env::var_os("CORNELL_SAMPLE")
        .map(std::path::PathBuf::from)
        .unwrap_or_else(embedded_dataset_dir);
    let ds = GraspDataset::open(&dir, &OpenOptions::default()).expect("dataset");
    // One prediction per image: its first positive turned by 20° and shifted by 5 px, so
    // both outcomes occur.
    let preds = Predictions {
        meta: None,
        images: ds
            .samples()
            .iter()
            .map(|s| {
                let g = s.positives[0];
                ImagePredictions {
                    id: s.id.to_string(),
                    grasps: vec![PredictedGrasp {
                        x: g.cx + 5.0,
                        angle_deg: g.angle.degrees() + 20.0,
                        ..PredictedGrasp::from_rect(&g, 1.0)
                    }],
                }
            })
            .collect(),
    };
    let pairs: usize = ds.samples().iter().map(|s| s.positives.len()).sum();
    println!(
        "{} images, {pairs} (prediction, ground truth) pairs per pass, from {}",
        ds.samples().len(),
        dir.display()
    );
    for p in Protocol::variants() {
        let mut rates = Vec::new();
        let mut acc = 0.0;
        for _ in 0..15 {
            let t = Instant::now();
            let mut n = 0;
            while t.elapsed().as_secs_f64() < 0.2 {
                acc = score(&ds, &Scope::All, &preds, "bench", &p)
                    .expect("score")
                    .accuracy;
                n += 1;
            }
            rates.push((n * pairs) as f64 / t.elapsed().as_secs_f64());
        }
        println!(
            "{:>13}: {:>10.0} pairs/s (median of 15; min {:.0}, max {:.0}); accuracy {:.1}%",
            p.name,
            median(&rates),
            rates.iter().copied().fold(f64::INFINITY, f64::min),
            rates.iter().copied().fold(0.0, f64::max),
            100.0 * acc
        );
    }
}
