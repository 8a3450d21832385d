//! The Burn side of the side-by-side benchmark against the PyTorch peer
//! (`scripts/pytorch-peer/peer.py`, same command line, same JSON line); `scripts/bench` runs
//! both and prints the table.
//!
//! ```text
//! cargo bench -p train --bench side_by_side -- --task infer|train [--batch N]
//!     [--threads T] [--warmup W] [--reps R] [--size 512] [--data DIR] [--seed S]
//!     [--device NAME] [--profile] [--json]
//! ```
//!
//! - `infer`: `R2cnnConfig::new().init(&device)` (ResNet-50 C4, the paper's defaults) on
//!   flex, then `forward_infer(image)`: image tensor in → sorted grasps out (batch 1).
//! - `train`: one step on the autodiff device: `forward_train`, backward of the summed
//!   losses, SGD step (lr 0.001, momentum 0.9, dampening 0, weight decay 0.0005).
//!
//! The optimiser is the one `crates/train/src/run.rs` trains with (`train::sgd`, PyTorch's
//! update); `--sgd burn` takes Burn's own `SgdConfig` (same settings, dampening 0) instead,
//! for comparison. The JSON line also carries the peak RSS of each stage of the last
//! training step (forward, backward, optimiser).
//!
//! Input: images `pcd0100`, `pcd0101`, … of the embedded synthetic data (or `--data`) through
//! the test transform (centre crop 320, resize to `--size`), with their positive rectangles.
//! Weights are random, seeded (`--seed`, default 0) and drawn in module order right after
//! `init` (Burn initialises parameters lazily, at first use), so every process with the same
//! seed has the same weights. `--save-weights FILE` writes them as safetensors (Burn's names
//! and layouts) and exits; the peer's `--weights FILE` loads them, so both sides can run the
//! very same network. `--threads T` runs the process with `RAYON_NUM_THREADS=T`
//! (re-executing itself when the variable differs). Peak RSS is `VmHWM` of
//! `/proc/self/status`.
//!
//! `--device` (any `train --device` name: `cuda`, `wgpu:cpu`…; default flex) runs either task
//! there; the weights are drawn on the CPU and moved, so every device runs the same network.
//! Every clock stops after `Device::sync` (GPU backends queue work asynchronously; on the
//! CPU backends it returns at once), and the first (warm-up) repetition, which on a GPU
//! compiles the kernels, is reported apart as `first_s`.
//!
//! `--profile` records the kernels' time in the last repetition (`r2cnn_ops::profile`: each
//! convolution and RoIAlign call by layer kind and pass — forward, backward-data,
//! backward-weights) and prints it as a markdown table before the result line, which gains
//! a `profile` field.
//!
//! `--task infer` first makes the process settings of the inference entry points, as `eval`
//! does (`detector::tune_for_inference`: `r2cnn_ops::memory::keep_freed_memory`, whose result
//! the result line records, and `r2cnn_ops::conv::keep_transformed_weights`, off with
//! `R2GRASP_KEEP_TRANSFORMED=0` for an A/B run); training runs with the defaults, as `train`
//! does.

use std::hint::black_box;
use std::path::PathBuf;
use std::time::Instant;

use burn::optim::decay::WeightDecayConfig;
use burn::optim::momentum::MomentumConfig;
use burn::optim::{GradientsParams, ModuleOptimizer, SgdConfig};
use burn::prelude::*;
use burn::store::{ModuleSnapshot, SafetensorsStore};
use cornell_data::augment::TestTransform;
use cornell_data::{GraspDataset, ImageId, OpenOptions, embedded_dataset_dir};
use grasp_geom::GraspRect;
use grasp_geom::rng::SplitMix64;
use r2cnn_model::input::images_to_tensor;
use r2cnn_model::{R2cnn, R2cnnConfig};
use r2cnn_ops::backend::DeviceSpec;
use serde_json::{Value, json};
use train::sgd::SgdSettings;

const USAGE: &str = "usage: side_by_side --task infer|train [--batch N] [--threads T] \
[--warmup W] [--reps R] [--size PX] [--data DIR] [--seed S] [--sgd ours|burn] \
[--device NAME] [--profile] [--json]\n       \
side_by_side --save-weights FILE [--seed S]";

#[derive(Debug)]
struct Args {
    task: String,
    batch: usize,
    threads: usize,
    warmup: usize,
    reps: usize,
    size: u32,
    data: Option<PathBuf>,
    seed: u64,
    json: bool,
    save_weights: Option<PathBuf>,
    burn_sgd: bool,
    device: DeviceSpec,
    profile: bool,
}

fn parse_args() -> Result<Args, String> {
    let mut a = Args {
        task: String::new(),
        batch: 1,
        threads: 2,
        warmup: 2,
        reps: 7,
        size: 512,
        data: None,
        seed: 0,
        json: false,
        save_weights: None,
        burn_sgd: false,
        device: DeviceSpec::FLEX,
        profile: false,
    };
    let mut it = std::env::args().skip(1);
    while let Some(flag) = it.next() {
        let mut value = || it.next().ok_or(format!("{flag} needs a value"));
        fn num<T: std::str::FromStr>(flag: &str, v: String) -> Result<T, String> {
            v.parse()
                .map_err(|_| format!("{flag} expects a number, got `{v}`"))
        }
        match flag.as_str() {
            "--task" => a.task = value()?,
            "--batch" => a.batch = num(&flag, value()?)?,
            "--threads" => a.threads = num(&flag, value()?)?,
            "--warmup" => a.warmup = num(&flag, value()?)?,
            "--reps" => a.reps = num(&flag, value()?)?,
            "--size" => a.size = num(&flag, value()?)?,
            "--seed" => a.seed = num(&flag, value()?)?,
            "--data" => a.data = Some(PathBuf::from(value()?)),
            "--json" => a.json = true,
            "--profile" => a.profile = true,
            "--sgd" => {
                a.burn_sgd = match value()?.as_str() {
                    "ours" => false,
                    "burn" => true,
                    v => return Err(format!("--sgd is ours or burn, got `{v}`")),
                }
            }
            "--device" => a.device = value()?.parse()?,
            "--save-weights" => a.save_weights = Some(PathBuf::from(value()?)),
            // `cargo bench` passes `--bench` to harness-less benches; `train` passes its
            // own selector on.
            "--bench" | FLAG => {}
            "-h" | "--help" => {
                println!("{USAGE}");
                std::process::exit(0);
            }
            other => return Err(format!("unknown argument `{other}`")),
        }
    }
    if a.save_weights.is_some() {
        return Ok(a);
    }
    match a.task.as_str() {
        "infer" if a.batch != 1 => {
            return Err("--task infer takes --batch 1 (forward_infer is one image)".into());
        }
        "infer" | "train" => {}
        "" => return Err("--task is required".into()),
        t => return Err(format!("--task is infer or train, got `{t}`")),
    }
    if a.batch == 0 || a.reps == 0 || a.threads == 0 {
        return Err("--batch, --reps and --threads must be positive".into());
    }
    Ok(a)
}

/// Runs this binary again with `RAYON_NUM_THREADS` set (the crate forbids `unsafe`, so the
/// variable cannot be set in-process), forwarding its exit status.
fn ensure_threads(threads: usize) {
    let want = threads.to_string();
    if std::env::var("RAYON_NUM_THREADS").ok().as_deref() == Some(want.as_str()) {
        return;
    }
    let exe = std::env::current_exe().expect("current executable");
    let status = std::process::Command::new(exe)
        .args(std::env::args_os().skip(1))
        .env("RAYON_NUM_THREADS", &want)
        .status()
        .expect("re-running with RAYON_NUM_THREADS");
    std::process::exit(status.code().unwrap_or(1));
}

fn cpu_model() -> String {
    std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("model name"))
                .and_then(|l| l.split_once(':'))
                .map(|(_, v)| v.trim().to_string())
        })
        .unwrap_or_else(|| "unknown".into())
}

/// A `/proc/self/status` memory line (`VmHWM`: peak resident set, `VmRSS`: now) in MiB.
fn status_mib(key: &str) -> f64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with(key))
                .and_then(|l| l.split_whitespace().nth(1))
                .and_then(|kb| kb.parse::<f64>().ok())
        })
        .map_or(f64::NAN, |kb| kb / 1024.0)
}

fn peak_rss_mib() -> f64 {
    status_mib("VmHWM:")
}

/// Resets the peak RSS (`VmHWM`) to the current RSS (Linux: "5" into `clear_refs`); false
/// where the kernel does not allow it.
fn reset_peak_rss() -> bool {
    std::fs::write("/proc/self/clear_refs", "5").is_ok()
}

/// `Σ (i + 1) · byte_i` over the RGB bytes, as the peer computes it.
fn checksum(img: &image::RgbImage) -> u64 {
    img.as_raw().iter().enumerate().fold(0u64, |acc, (i, &b)| {
        acc.wrapping_add((i as u64 + 1).wrapping_mul(u64::from(b)))
    })
}

fn median(sorted: &[f64]) -> f64 {
    let n = sorted.len();
    if n % 2 == 1 {
        sorted[n / 2]
    } else {
        (sorted[n / 2 - 1] + sorted[n / 2]) / 2.0
    }
}

fn r(v: f64, digits: i32) -> f64 {
    let p = 10f64.powi(digits);
    (v * p).round() / p
}

/// The default network (ResNet-50 C4) with seeded weights, drawn on the CPU and moved to
/// `device` (which may be an autodiff device).
fn init_model(device: &Device, seed: u64) -> R2cnn {
    Device::flex().seed(seed);
    R2cnnConfig::new().init_on_host(device)
}

/// Waits for the device's queued work (a no-op on the CPU backends).
fn sync(device: &Device) {
    if let Err(e) = device.sync() {
        eprintln!("the device failed: {e:?}");
        std::process::exit(1);
    }
}

/// The first argument that makes the `train` binary run this bench (`train --side-by-side
/// ARGS`): the GPU check carries one binary for both.
pub const FLAG: &str = "--side-by-side";

/// The bench: parses its arguments, runs the task, prints the figures (or the JSON line).
pub fn main() {
    let args = parse_args().unwrap_or_else(|e| {
        eprintln!("{e}\n{USAGE}");
        std::process::exit(2);
    });
    if let Some(path) = &args.save_weights {
        let model = init_model(&Device::flex(), args.seed);
        let mut store = SafetensorsStore::from_file(path).overwrite(true);
        model.save_into(&mut store).unwrap_or_else(|e| {
            eprintln!("saving {}: {e}", path.display());
            std::process::exit(1);
        });
        eprintln!("wrote the seed-{} weights to {}", args.seed, path.display());
        return;
    }
    ensure_threads(args.threads);

    let dir = args.data.clone().unwrap_or_else(embedded_dataset_dir);
    let ds = GraspDataset::open(&dir, &OpenOptions::default()).expect("dataset");
    let transform = TestTransform {
        out_size: args.size,
        ..TestTransform::default()
    };
    let inputs: Vec<(image::RgbImage, Vec<GraspRect>)> = (0..args.batch)
        .map(|i| {
            let s = ds.get(ImageId(100 + i as u32)).expect("image pcd0100 + i");
            let out = transform
                .apply(&s.load_image().expect("image"), &s.positives, &s.negatives)
                .expect("test transform");
            (out.image, out.positives)
        })
        .collect();
    let images: Vec<&image::RgbImage> = inputs.iter().map(|(i, _)| i).collect();
    let targets: Vec<Vec<GraspRect>> = inputs.iter().map(|(_, t)| t.clone()).collect();

    let baseline_rss = status_mib("VmRSS:");
    // The peak RSS that the per-stage measurement of a training run resets (kept here).
    let mut earlier_peak = f64::NAN;
    let plain = args.device.device(0).unwrap_or_else(|e| {
        eprintln!("{e}");
        std::process::exit(1);
    });
    let mut first_s = f64::NAN;
    let mut times = Vec::with_capacity(args.reps);
    let mut extra = serde_json::Map::new();
    // The last repetition's kernel times (`--profile`) and its wall time.
    let mut profile = None;
    if args.task == "infer" {
        // As the inference entry points do (`eval`); the weight cache off again for an A/B.
        let kept = detector::tune_for_inference();
        extra.insert("keep_freed_memory".into(), kept.into());
        let mut transformed = r2cnn_ops::conv::DEFAULT_TRANSFORMED_WEIGHT_BYTES;
        if std::env::var("R2GRASP_KEEP_TRANSFORMED").as_deref() == Ok("0") {
            transformed = 0;
            r2cnn_ops::conv::keep_transformed_weights(0);
        }
        extra.insert("keep_transformed_bytes".into(), transformed.into());
        let model = init_model(&plain, args.seed);
        let x = images_to_tensor(&images, &plain);
        sync(&plain);
        let mut dets = Vec::new();
        for k in 0..args.warmup + args.reps {
            let profiled = args.profile && k + 1 == args.warmup + args.reps;
            if profiled {
                r2cnn_ops::profile::start();
            }
            let t = Instant::now();
            dets = black_box(model.forward_infer(x.clone()));
            sync(&plain);
            let dt = t.elapsed().as_secs_f64();
            if profiled {
                profile = Some((r2cnn_ops::profile::stop(), dt));
            }
            if k == 0 {
                first_s = dt;
            }
            if k >= args.warmup {
                times.push(dt);
            }
        }
        extra.insert("detections".into(), json!(dets.len()));
        if let Some(g) = dets.first() {
            let q = g.rect;
            extra.insert(
                "top1".into(),
                json!([
                    r(q.cx, 3),
                    r(q.cy, 3),
                    r(q.w, 3),
                    r(q.h, 3),
                    r(q.angle.degrees(), 3),
                    r(g.score, 4)
                ]),
            );
        }
    } else {
        let device = plain.clone().autodiff();
        let mut model = init_model(&device, args.seed);
        let (momentum, weight_decay) = (0.9, 0.0005);
        let mut optim: ModuleOptimizer = if args.burn_sgd {
            SgdConfig::new()
                .with_momentum(Some(MomentumConfig {
                    momentum,
                    dampening: 0.0,
                    nesterov: false,
                }))
                .with_weight_decay(Some(WeightDecayConfig {
                    penalty: weight_decay as f32,
                }))
                .init()
        } else {
            SgdSettings {
                momentum,
                dampening: 0.0,
                weight_decay,
            }
            .init()
        };
        extra.insert(
            "sgd".into(),
            json!(if args.burn_sgd { "burn" } else { "ours" }),
        );
        let x = images_to_tensor(&images, &device);
        sync(&device);
        let mut values = Vec::new();
        let mut split: Vec<[f64; 3]> = Vec::new();
        let mut stage_peaks = [f64::NAN; 3];
        for k in 0..args.warmup + args.reps {
            // The last repetition also records the peak RSS of each stage (the peak so far is
            // kept first: resetting forgets it).
            let last = k + 1 == args.warmup + args.reps;
            if last {
                earlier_peak = peak_rss_mib();
            }
            let last = last && reset_peak_rss();
            let mut stage_peak = |i: usize| {
                if last {
                    stage_peaks[i] = peak_rss_mib();
                    reset_peak_rss();
                }
            };
            let profiled = args.profile && k + 1 == args.warmup + args.reps;
            if profiled {
                r2cnn_ops::profile::start();
            }
            let t = Instant::now();
            let mut rng = SplitMix64::new(args.seed.wrapping_add(k as u64));
            let losses = model.forward_train(x.clone(), &targets, &mut rng);
            // Reading the loss values back ends the (eager) forward pass.
            values = losses.values();
            let t_fwd = t.elapsed().as_secs_f64();
            stage_peak(0);
            let grads = GradientsParams::from_grads(losses.total().backward(), &model);
            sync(&device);
            let t_bwd = t.elapsed().as_secs_f64();
            stage_peak(1);
            model = optim.step(0.001, model, grads);
            sync(&device);
            if profiled {
                profile = Some((r2cnn_ops::profile::stop(), t.elapsed().as_secs_f64()));
            }
            stage_peak(2);
            if k == 0 {
                first_s = t.elapsed().as_secs_f64();
            }
            if k >= args.warmup {
                let all = t.elapsed().as_secs_f64();
                times.push(all);
                split.push([t_fwd, t_bwd - t_fwd, all - t_bwd]);
            }
        }
        if !split.is_empty() {
            let med = |i: usize| {
                let mut v: Vec<f64> = split.iter().map(|s| s[i]).collect();
                v.sort_by(f64::total_cmp);
                r(median(&v), 4)
            };
            extra.insert(
                "split_s".into(),
                json!({"forward": med(0), "backward": med(1), "optimizer": med(2)}),
            );
        }
        // The overall peak is the larger of the peak before the last step and its stages'.
        earlier_peak = stage_peaks.iter().copied().fold(earlier_peak, f64::max);
        if stage_peaks.iter().all(|p| p.is_finite()) {
            extra.insert(
                "stage_peak_rss_mib".into(),
                json!({"forward": r(stage_peaks[0], 1), "backward": r(stage_peaks[1], 1),
                       "optimizer": r(stage_peaks[2], 1)}),
            );
        }
        let total: f64 = values.iter().map(|(_, v)| v).sum();
        extra.insert("loss".into(), json!(r(total, 5)));
        let by_name: serde_json::Map<String, Value> = values
            .iter()
            .map(|(k, v)| (k.to_string(), json!(r(*v, 5))))
            .collect();
        extra.insert("losses".into(), Value::Object(by_name));
        // Unrounded, for comparing backends (scripts/gpu-check: step-1 losses, cuda vs flex).
        let exact: serde_json::Map<String, Value> = values
            .iter()
            .map(|(k, v)| (k.to_string(), json!(v)))
            .collect();
        extra.insert("losses_exact".into(), Value::Object(exact));
    }

    let mut sorted = times.clone();
    sorted.sort_by(f64::total_cmp);
    let peak_rss = peak_rss_mib().max(earlier_peak);
    let mut rec = json!({
        "side": "burn",
        "task": args.task,
        "batch": args.batch,
        "threads": args.threads,
        "size": args.size,
        "warmup": args.warmup,
        "reps": args.reps,
        "times_s": times.iter().map(|&t| r(t, 6)).collect::<Vec<_>>(),
        "median_s": r(median(&sorted), 6),
        "min_s": r(sorted[0], 6),
        "max_s": r(sorted[sorted.len() - 1], 6),
        "peak_rss_mib": r(peak_rss, 1),
        "baseline_rss_mib": r(baseline_rss, 1),
        "weights": format!("seed-{}", args.seed),
        "backend": args.device.backend.name(),
        "device": args.device.to_string(),
        "first_s": r(first_s, 6),
        "features": r2cnn_ops::backend::features(),
        "cpu": cpu_model(),
        "input_checksums": images.iter().copied().map(checksum).collect::<Vec<_>>(),
        "ground_truths": targets.iter().map(Vec::len).collect::<Vec<_>>(),
    });
    if let Value::Object(m) = &mut rec {
        m.extend(extra);
    }
    if let Some((totals, whole_s)) = &profile {
        let (table, value) = profile_table(totals, args.size as usize, *whole_s);
        println!(
            "burn {} batch {}, {} threads: kernel times of the last repetition ({:.3} s)\n\n{table}",
            args.task, args.batch, args.threads, whole_s
        );
        if let Value::Object(m) = &mut rec {
            m.insert("profile".into(), value);
        }
    }
    if args.json {
        println!("{rec}");
    } else {
        println!(
            "burn {} batch {}, {} threads: median {:.3} s (min {:.3}, max {:.3}; {} reps after {} warm-up), peak RSS {:.0} MiB; features {:?}",
            args.task,
            args.batch,
            args.threads,
            median(&sorted),
            sorted[0],
            sorted[sorted.len() - 1],
            args.reps,
            args.warmup,
            peak_rss,
            r2cnn_ops::backend::features()
        );
    }
}

/// The layer kind a profiled kernel call belongs to, from its shape at input side `size`:
/// the stage by the output's stride (stem /2, layer1 /4, layer2 /8, layer3 and the RPN /16),
/// the kernel size, `/2` for the strided ones.
fn layer_kind(key: &r2cnn_ops::profile::Key, size: usize) -> String {
    let [_, c, h, _] = key.input;
    match key.op {
        "conv" => {
            let [o, kh, kw, stride] = key.shape;
            let out_h = h.div_ceil(stride.max(1)).max(1);
            let step = (size as f64 / out_h as f64).round() as usize;
            let strided = if stride > 1 { " /2" } else { "" };
            let stage = match (step, kh, c, o) {
                (_, 7, ..) => "stem".to_string(),
                (16, 3, 1024, _) => "RPN".to_string(),
                (16, 1, 1024, o) if o < 64 => "RPN heads".to_string(),
                (4, ..) => "layer1".to_string(),
                (8, ..) => "layer2".to_string(),
                (16, ..) => "layer3".to_string(),
                (s, ..) => format!("stride {s}"),
            };
            format!("{stage} {kh}x{kw}{strided}")
        }
        "roi_align" => "RoIAlign".to_string(),
        op => op.to_string(),
    }
}

/// The profile of one more repetition as markdown rows (layer kind, then seconds per pass
/// and calls) and as JSON.
fn profile_table(
    totals: &std::collections::BTreeMap<r2cnn_ops::profile::Key, r2cnn_ops::profile::Total>,
    size: usize,
    whole_s: f64,
) -> (String, Value) {
    use r2cnn_ops::profile::Pass;
    let passes = [Pass::Forward, Pass::BackwardData, Pass::BackwardWeights];
    // kind -> (seconds per pass, calls, kernels)
    let mut rows: std::collections::BTreeMap<String, ([f64; 3], u64, Vec<&str>)> =
        Default::default();
    for (key, total) in totals {
        let row = rows.entry(layer_kind(key, size)).or_default();
        let p = passes.iter().position(|p| *p == key.pass).unwrap_or(0);
        row.0[p] += total.seconds;
        if key.pass == Pass::Forward {
            row.1 += total.calls;
        }
        if !row.2.contains(&key.kernel) {
            row.2.push(key.kernel);
        }
    }
    let order = |kind: &str| -> usize {
        ["stem", "layer1", "layer2", "layer3", "RPN", "RoIAlign"]
            .iter()
            .position(|p| kind.starts_with(p))
            .unwrap_or(9)
    };
    let mut kinds: Vec<_> = rows.into_iter().collect();
    kinds.sort_by_key(|(kind, _)| (order(kind), kind.clone()));
    let mut md = String::from(
        "| layer kind | kernels | calls | forward s | backward-data s | backward-weights s | share |\n|---|---|---|---|---|---|---|\n",
    );
    let mut json_rows = Vec::new();
    let mut profiled = 0.0;
    for (kind, (s, calls, kernels)) in &kinds {
        let sum: f64 = s.iter().sum();
        profiled += sum;
        md += &format!(
            "| {kind} | {} | {calls} | {:.4} | {:.4} | {:.4} | {:.1} % |\n",
            kernels.join(", "),
            s[0],
            s[1],
            s[2],
            100.0 * sum / whole_s
        );
        json_rows.push(json!({"kind": kind, "kernels": kernels, "calls": calls,
            "forward_s": r(s[0], 5), "backward_data_s": r(s[1], 5),
            "backward_weights_s": r(s[2], 5)}));
    }
    let rest = (whole_s - profiled).max(0.0);
    md += &format!(
        "| everything else (fc head, element-wise, losses, proposals, NMS, optimiser) | | | | | | {:.1} % ({rest:.4} s) |\n",
        100.0 * rest / whole_s
    );
    (
        md,
        json!({"whole_s": r(whole_s, 5), "rest_s": r(rest, 5), "rows": json_rows}),
    )
}
