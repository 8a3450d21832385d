//! `eval`: scoring, running trained models, pictures, the detection service and export.
//! Cross validation and Table 1 train, so they are `train crossval` and `train table1`.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{Context, Result, bail};
use clap::{Parser, Subcommand};
use cornell_data::split::SplitKind;
use cornell_data::{GraspDataset, OpenOptions, embedded_dataset_dir};
use detector::fold::dataset_dir;
use detector::{Detector, RunLayout, Which};
use eval::predictions::{PredictedGrasp, Predictions};
use eval::render::{GalleryOptions, gallery, overlay_labelled, run_gallery, write_png};
use eval::runner::{EvalImages, evaluate};
use eval::score::{Protocol, Scope, ScoreReport, protocols_table, score};
use eval::serve::ServeOptions;
use eval::{plot, write_atomic};
use serde_json::json;

#[derive(Parser, Debug)]
#[command(
    name = "eval",
    version,
    about = "Score grasp predictions with the rectangle metric, run trained R2CNN models, serve and export them"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(clap::Args, Debug, Clone)]
struct ProtocolArgs {
    /// Angle threshold in degrees (paper: 30, strict <).
    #[arg(long, default_value_t = 30.0)]
    angle_deg: f64,
    /// Jaccard threshold (paper: 0.25, strict >).
    #[arg(long, default_value_t = 0.25)]
    iou: f64,
}

impl ProtocolArgs {
    fn protocol(&self) -> Protocol {
        Protocol::with_thresholds(self.angle_deg, self.iou)
    }
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Score a predictions file (original image pixels) against a dataset.
    Score(ScoreArgs),
    /// Evaluate a trained run on its fold's test images: predictions, results, accuracy, fps.
    Run(RunArgs),
    /// Detect grasps on one image; print them as JSON, optionally draw them.
    Detect(DetectArgs),
    /// A contact sheet of correct and wrong top-1 predictions next to the ground truth.
    Gallery(GalleryArgs),
    /// Plot a run's metrics.jsonl (losses, validation accuracy) as a PNG.
    Plot(PlotArgs),
    /// An HTTP detection service over one trained model: POST /detect (a PNG/JPEG body) ->
    /// JSON grasps, GET /health. Writes nothing; prints the address it listens on.
    Serve(ServeArgs),
    /// Write a trained model's weights as safetensors with the PyTorch peer's key names
    /// (scripts/pytorch-peer loads it), its config and test transform in the metadata.
    Export(ExportArgs),
}

/// The options of `eval score`.
#[derive(clap::Args, Debug)]
struct ScoreArgs {
    /// Dataset folder, Cornell or Jacquard (default: the embedded data/cornell-synth).
    #[arg(long)]
    dataset: Option<PathBuf>,
    /// The predictions JSON file.
    #[arg(long)]
    predictions: PathBuf,
    #[command(flatten)]
    protocol: ProtocolArgs,
    /// Score only this fold's test images (with --split and --seed).
    #[arg(long)]
    fold: Option<usize>,
    /// `image` or `object` (with --fold).
    #[arg(long, default_value = "image")]
    split: String,
    /// Split seed (with --fold).
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// A split file (`cornell-data split --write FILE`): --fold's test images are its images
    /// of that fold (instead of --split and --seed).
    #[arg(long, requires = "fold")]
    splits: Option<PathBuf>,
    /// `protocols`: also score under the variants found in public code, side by side.
    #[arg(long)]
    report: Option<String>,
    /// Per-image results JSON.
    #[arg(long)]
    out: Option<PathBuf>,
    /// A contact sheet of correct and wrong predictions (PNG).
    #[arg(long)]
    gallery: Option<PathBuf>,
}

/// The options of `eval run`.
#[derive(clap::Args, Debug)]
struct RunArgs {
    /// Run directory (best.ckpt, else last.ckpt) or a .ckpt file.
    #[arg(long)]
    checkpoint: PathBuf,
    /// Another test fold than the run's.
    #[arg(long)]
    fold: Option<usize>,
    /// Another split than the run's (`image` or `object`).
    #[arg(long)]
    split: Option<SplitKind>,
    /// Another split file than the run's (`cornell-data split --write FILE`; sets data.splits).
    #[arg(long, conflicts_with = "all")]
    splits: Option<PathBuf>,
    /// Another dataset than the run's (a Cornell or Jacquard folder): its fold's test images, or
    /// every image with --all.
    #[arg(long)]
    dataset: Option<PathBuf>,
    /// Every image of the dataset, not one fold's test images.
    #[arg(long, conflicts_with_all = ["fold", "split"])]
    all: bool,
    /// Use last.ckpt even when best.ckpt exists.
    #[arg(long)]
    last: bool,
    /// Compute device (default: the run's).
    #[arg(long)]
    device: Option<String>,
    #[command(flatten)]
    protocol: ProtocolArgs,
    /// Untimed passes before timing.
    #[arg(long, default_value_t = 2)]
    warmup: usize,
    /// Output folder (default: the run directory): predictions.json, results.json (and
    /// gallery.png) are written there, replacing an earlier eval run's; the run's config,
    /// metrics and checkpoints are never touched.
    #[arg(long)]
    out: Option<PathBuf>,
    /// Also write gallery.png there.
    #[arg(long)]
    gallery: bool,
}

/// The options of `eval detect`.
#[derive(clap::Args, Debug)]
struct DetectArgs {
    /// Run directory or .ckpt file.
    #[arg(long)]
    checkpoint: PathBuf,
    /// One image (PNG or JPEG): its grasps printed as JSON.
    #[arg(long, required_unless_present = "images", conflicts_with = "images")]
    image: Option<PathBuf>,
    /// Images and folders (searched recursively for .png, .jpg, .jpeg): every image's grasps
    /// into --predictions, in the format `eval score` reads (ids: Cornell's pcdNNNN, Jacquard's N_ID, else the
    /// file stem), with a progress bar.
    #[arg(long, num_args = 1.., requires = "predictions")]
    images: Vec<PathBuf>,
    /// The predictions JSON to write (with --images; replaced if it exists).
    #[arg(long, requires = "images")]
    predictions: Option<PathBuf>,
    /// With --images: an overlay per image in this folder, OVERLAYS/ID.png.
    #[arg(long, requires = "images")]
    overlays: Option<PathBuf>,
    /// The depth: with --image its depth file, with --images a folder of depth files named as
    /// the images (NAME.tiff|.tif|.png|.npy for NAME.png, or the image's id). Read for a
    /// network that reads depth (data.input rgd, rgbd or depth; float32 TIFF, metres) and for
    /// --camera (16-bit PNG/TIFF and .npy too). Default: the depth beside each image,
    /// pcdNNNNd.tiff beside pcdNNNNr.png, N_ID_perfect_depth.tiff beside Jacquard's N_ID_RGB.png.
    #[arg(long)]
    depth: Option<PathBuf>,
    /// With --image: draw the grasps into this PNG (with --camera, each labelled with its
    /// opening width in mm).
    #[arg(long, conflicts_with = "images")]
    out: Option<PathBuf>,
    #[command(flatten)]
    pose: PoseArgs,
    /// Grasps to print, keep and draw per image (1 = the single-grasp answer).
    #[arg(long, default_value_t = 1)]
    top: usize,
    /// Compute device (default: the run's).
    #[arg(long)]
    device: Option<String>,
}

/// The metric-pose flags of `eval detect` and `eval serve`.
#[derive(clap::Args, Debug)]
struct PoseArgs {
    /// A camera (ROS CameraInfo .yaml, RealSense .json, r2grasp .toml) to give each grasp its
    /// pose in metres from the image's depth (16-bit units times the camera's depth_unit, or
    /// float32 metres).
    #[arg(long)]
    camera: Option<PathBuf>,
    /// With --camera: a gripper TOML (max_opening, jaw_width, finger_depth in metres); each
    /// pose says whether it fits.
    #[arg(long, requires = "camera")]
    gripper: Option<PathBuf>,
    /// With --gripper: drop the grasps it cannot open to before taking the top ones.
    #[arg(long, requires = "gripper")]
    only_fitting: bool,
    /// With --camera: approach against the fitted surface normal, not along the optical axis.
    #[arg(long, requires = "camera")]
    normal: bool,
}

impl PoseArgs {
    /// The pose options the flags ask for (`None` without --camera).
    fn options(&self) -> Result<Option<detector::PoseOptions>> {
        let Some(camera) = &self.camera else {
            return Ok(None);
        };
        Ok(Some(detector::PoseOptions {
            camera: cornell_data::camera_file::read_camera(camera)?,
            gripper: self
                .gripper
                .as_deref()
                .map(cornell_data::camera_file::read_gripper)
                .transpose()?,
            approach: if self.normal {
                grasp_geom::Approach::SurfaceNormal
            } else {
                grasp_geom::Approach::OpticalAxis
            },
            only_fitting: self.only_fitting,
        }))
    }
}

/// The options of `eval serve`.
#[derive(clap::Args, Debug)]
struct ServeArgs {
    /// Run directory or .ckpt file.
    #[arg(long)]
    checkpoint: PathBuf,
    /// Address to listen on (port 0: any free port, printed at start).
    #[arg(long, default_value_t = ServeOptions::default().listen)]
    listen: std::net::SocketAddr,
    /// Detections running at once (the CPU backends use every core for one).
    #[arg(long, default_value_t = ServeOptions::default().concurrency as u32,
          value_parser = clap::value_parser!(u32).range(1..))]
    concurrency: u32,
    /// Requests waiting beyond those running; more are answered 503 at once.
    #[arg(long, default_value_t = ServeOptions::default().queue as u32)]
    queue: u32,
    /// Largest request body in bytes (larger: 413).
    #[arg(long, default_value_t = ServeOptions::default().max_body_bytes)]
    max_body_bytes: usize,
    /// Milliseconds from a request's arrival to its answer, waiting included (later: 504).
    #[arg(long, default_value_t = ServeOptions::default().timeout.as_millis() as u64,
          value_parser = clap::value_parser!(u64).range(1..))]
    timeout_ms: u64,
    /// Compute device (default: the run's).
    #[arg(long)]
    device: Option<String>,
    #[command(flatten)]
    pose: PoseArgs,
}

/// The options of `eval export`.
#[derive(clap::Args, Debug)]
struct ExportArgs {
    /// Run directory or .ckpt file.
    #[arg(long)]
    checkpoint: PathBuf,
    /// The safetensors file to write (replaced if it exists).
    #[arg(long)]
    out: PathBuf,
    /// Export last.ckpt even where the run has a best.ckpt.
    #[arg(long)]
    last: bool,
}

/// The options of `eval gallery`.
#[derive(clap::Args, Debug)]
struct GalleryArgs {
    /// Dataset folder, Cornell or Jacquard (default: the embedded data).
    #[arg(long)]
    dataset: Option<PathBuf>,
    /// The predictions JSON file.
    #[arg(long)]
    predictions: PathBuf,
    /// The PNG to write.
    #[arg(long)]
    out: PathBuf,
    /// At most this many correct and this many wrong tiles.
    #[arg(long, default_value_t = 12)]
    max: usize,
}

/// The options of `eval plot`.
#[derive(clap::Args, Debug)]
struct PlotArgs {
    /// Run directory (or the metrics.jsonl itself).
    #[arg(long)]
    run: PathBuf,
    /// The PNG to write (default: RUN/curves.png).
    #[arg(long)]
    out: Option<PathBuf>,
}

fn open_dataset(dir: Option<&Path>, min_size: u32) -> Result<GraspDataset> {
    let dir = dir.map_or_else(embedded_dataset_dir, Path::to_path_buf);
    Ok(GraspDataset::open(
        &dir,
        &OpenOptions {
            min_image_size: min_size,
            ..Default::default()
        },
    )?)
}

fn write_json(path: &Path, v: &impl serde::Serialize) -> Result<()> {
    write_atomic(path, serde_json::to_string_pretty(v)?.as_bytes())
        .with_context(|| format!("writing {}", path.display()))
}

fn print_report(report: &ScoreReport) {
    println!("{}", report.summary_line());
    println!("{}", report.top_k_line());
    if !report.per_object.is_empty() {
        let worst: Vec<String> = report
            .per_object
            .iter()
            .take(5)
            .map(|o| format!("{} {} {}/{}", o.object, o.description, o.correct, o.images))
            .collect();
        println!(
            "per object ({} objects; worst first, the report has all): {}",
            report.per_object.len(),
            worst.join(", ")
        );
    }
    println!("protocol: {}", report.protocol);
    if !report.missing.is_empty() {
        println!(
            "{} images had no predictions (counted wrong): {}",
            report.missing.len(),
            report.missing.join(" ")
        );
    }
    if !report.no_grasps.is_empty() {
        println!(
            "{} images had an entry without grasps (counted wrong): {}",
            report.no_grasps.len(),
            report.no_grasps.join(" ")
        );
    }
}

/// The subcommands that moved to `train`, where training lives.
const MOVED_TO_TRAIN: [&str; 2] = ["crossval", "table1"];

fn main() -> ExitCode {
    if let Some(cmd) = std::env::args()
        .nth(1)
        .filter(|a| MOVED_TO_TRAIN.contains(&a.as_str()))
    {
        eprintln!(
            "error: `eval {cmd}` is now `train {cmd}`, with the same options (it trains, so it \
             lives with training): cargo run --release -p train -- {cmd} ..."
        );
        return ExitCode::from(2);
    }
    let cli = Cli::parse();
    // Every command runs the network and none trains: freed buffers stay in the heap for the
    // next image (`r2cnn_ops::memory`; false only where the allocator is not glibc's), the
    // Winograd convolutions keep their transformed weights (`r2cnn_ops::conv`).
    detector::tune_for_inference();
    // `eval score ... | head`: end quietly when the reader goes away, as any Unix tool does.
    // Not for the service, which must outlive whoever reads its log (its sockets never
    // raise SIGPIPE: std sends with MSG_NOSIGNAL).
    if !matches!(cli.command, Command::Serve(_)) {
        sigpipe::reset();
    }
    match dispatch(cli.command) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            // `{:#}`: the error and its causes, joined by ": ".
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}

/// One function per subcommand.
fn dispatch(cmd: Command) -> Result<()> {
    match cmd {
        Command::Score(a) => score_command(a),
        Command::Run(a) => run_command(a),
        Command::Detect(a) => detect_command(a),
        Command::Gallery(a) => gallery_command(a),
        Command::Plot(a) => plot_command(a),
        Command::Serve(a) => serve_command(a),
        Command::Export(a) => export_command(a),
    }
}

/// `eval score`: score a predictions file (original image pixels) against a dataset.
fn score_command(args: ScoreArgs) -> Result<()> {
    let ScoreArgs {
        dataset,
        predictions,
        protocol,
        fold,
        split,
        seed,
        splits,
        report,
        out,
        gallery: gallery_png,
    } = args;
    let ds = open_dataset(dataset.as_deref(), 1)?;
    let preds = Predictions::read(&predictions)?;
    let scope = match (fold, splits) {
        (None, _) => Scope::All,
        (Some(f), None) => Scope::fold(&ds, split.parse()?, f, seed)?,
        (Some(f), Some(file)) => Scope::fold_of_file(&ds, &file, f)?,
    };
    let name = predictions.display().to_string();
    let main = score(&ds, &scope, &preds, &name, &protocol.protocol())?;
    print_report(&main);
    match report.as_deref() {
        None => {}
        Some("protocols") => {
            let reports = Protocol::variants()
                .iter()
                .map(|p| score(&ds, &scope, &preds, &name, p))
                .collect::<Result<Vec<_>, _>>()?;
            println!("\nthe same predictions under the protocols found in public code:\n");
            print!("{}", protocols_table(&reports));
        }
        Some(other) => bail!("--report {other}: the only report is `protocols`"),
    }
    if let Some(o) = out {
        write_json(&o, &main)?;
        println!("per-image results: {}", o.display());
    }
    if let Some(g) = gallery_png {
        write_png(&g, &gallery(&ds, &main, &GalleryOptions::default())?)?;
        println!("gallery: {}", g.display());
    }
    Ok(())
}

/// `eval run`: evaluate a trained run on its fold's test images: predictions, results, accuracy, fps.
fn run_command(args: RunArgs) -> Result<()> {
    let RunArgs {
        checkpoint,
        fold,
        split,
        splits,
        dataset,
        all,
        last,
        device,
        protocol,
        warmup,
        out,
        gallery: want_gallery,
    } = args;
    let which = Which::last_if(last);
    let detector = Detector::load(&checkpoint, which, device.as_deref())?;
    let mut cfg = detector.config().clone();
    if let Some(f) = fold {
        cfg.data.fold = f;
    }
    if let Some(s) = split {
        cfg.data.split = s;
    }
    if let Some(s) = splits {
        cfg.data.splits = s.display().to_string();
    }
    if let Some(d) = dataset {
        cfg.data.dataset = d.display().to_string();
    }
    cfg.validate()?;
    let images = if all {
        EvalImages::All
    } else {
        EvalImages::FoldTest
    };
    let e = evaluate(&detector, &cfg, images, &protocol.protocol(), warmup)?;
    let dir = out.unwrap_or_else(|| {
        if checkpoint.is_dir() {
            checkpoint.clone()
        } else {
            checkpoint
                .parent()
                .map_or_else(|| PathBuf::from("."), Path::to_path_buf)
        }
    });
    println!(
        "{}: {} on {}",
        detector.source().unwrap_or(&checkpoint).display(),
        e.scope,
        dataset_dir(&cfg.data.dataset).display()
    );
    print_report(&e.report);
    println!("{}", e.timing.summary_line());
    let layout = RunLayout::new(&dir);
    let pp = layout.predictions();
    e.predictions
        .write(&pp)
        .with_context(|| format!("writing {}", pp.display()))?;
    let rp = layout.results();
    write_json(&rp, &e.report)?;
    println!(
        "predictions: {}\nper-image results: {}",
        pp.display(),
        rp.display()
    );
    if want_gallery {
        let g = layout.gallery();
        write_png(&g, &run_gallery(&cfg, &e.report)?)?;
        println!("gallery: {}", g.display());
    }
    Ok(())
}

/// `eval detect`: detect grasps on one image; print them as JSON, optionally draw them.
fn detect_command(args: DetectArgs) -> Result<()> {
    let DetectArgs {
        checkpoint,
        image,
        images,
        predictions,
        overlays,
        depth,
        out,
        pose,
        top,
        device,
    } = args;
    let pose = pose.options()?;
    let detector = Detector::load(&checkpoint, Which::BestOrLast, device.as_deref())?;
    let Some(image) = image else {
        if let Some(d) = &depth
            && !d.is_dir()
        {
            bail!(
                "--depth {}: with --images, --depth is a folder of depth files named as the images",
                d.display()
            );
        }
        let files = eval::batch::image_files(&images)?;
        let opts = eval::batch::BatchOptions {
            keep: Some(top),
            draw: top,
            overlays: overlays.clone(),
            progress: std::io::IsTerminal::is_terminal(&std::io::stderr()),
            pose,
            depth_dir: depth,
        };
        let preds = eval::batch::detect_images(&detector, &files, &opts)?;
        let path = predictions.expect("clap requires --predictions with --images");
        preds
            .write(&path)
            .with_context(|| format!("writing {}", path.display()))?;
        println!("{} images: predictions {}", files.len(), path.display());
        if let Some(o) = overlays {
            println!("overlays: {}/", o.display());
        }
        return Ok(());
    };
    let img = cornell_data::load_rgb(&image)?;
    let found: Vec<eval::batch::FoundGrasp> = match &pose {
        Some(opts) => {
            let depth_path = match &depth {
                Some(p) => p.clone(),
                None => detector::input::depth_beside(&image)?,
            };
            let posed = eval::batch::detect_posed_file(&detector, &image, &img, &depth_path, opts)?;
            eval::batch::posed_predictions(&posed)
        }
        None => {
            let depth = match (detector.input().uses_depth(), depth) {
                (false, Some(d)) => bail!(
                    "--depth {}: this network reads data.input = \"rgb\" and no depth (give \
                     --camera to turn grasps into poses with it)",
                    d.display()
                ),
                (false, None) => None,
                (true, d) => {
                    let path = match d {
                        Some(p) => p,
                        None => detector::input::depth_beside(&image)?,
                    };
                    Some(cornell_data::load_depth(&path)?)
                }
            };
            detector
                .detect_with_depth(&img, depth.as_ref())?
                .iter()
                .map(|g| {
                    (
                        g.rect,
                        PredictedGrasp::from_rect(&g.rect, g.score),
                        eval::render::grasp_label(g.score, None),
                    )
                })
                .collect()
        }
    };
    let shown: Vec<&PredictedGrasp> = found.iter().take(top).map(|(_, g, _)| g).collect();
    let mut summary = json!({
        "image": image.display().to_string(),
        "checkpoint": detector.source().map(|p| p.display().to_string()),
        "inclined_nms": detector.inclined_nms(),
        "detections": found.len(),
        "grasps": shown,
    });
    if let Some(opts) = &pose {
        summary["camera"] = eval::batch::camera_json(opts);
    }
    println!("{}", serde_json::to_string_pretty(&summary)?);
    if let Some(o) = out {
        let labelled: Vec<_> = found.iter().map(|(r, _, l)| (*r, l.clone())).collect();
        write_png(&o, &overlay_labelled(&img, &labelled, top))?;
        eprintln!("overlay: {}", o.display());
    }
    Ok(())
}

/// `eval serve`: the HTTP detection service.
fn serve_command(args: ServeArgs) -> Result<()> {
    let ServeArgs {
        checkpoint,
        listen,
        concurrency,
        queue,
        max_body_bytes,
        timeout_ms,
        device,
        pose,
    } = args;
    let pose_options = pose.options()?;
    let detector = Detector::load(&checkpoint, Which::BestOrLast, device.as_deref())?;
    let source = detector.source().map(|p| p.display().to_string());
    let opts = ServeOptions {
        listen,
        concurrency: concurrency as usize,
        queue: queue as usize,
        max_body_bytes,
        timeout: std::time::Duration::from_millis(timeout_ms),
        pose: pose_options,
        camera_file: pose.camera.as_ref().map(|p| p.display().to_string()),
        ..Default::default()
    };
    let backend = detector.backend();
    eval::serve::serve(detector, opts, |addr| {
        eprintln!(
            "serving {} on {backend}: POST /detect, GET /health",
            source.unwrap_or_default()
        );
        // One line on stdout, for scripts that start the service on port 0.
        println!("listening on http://{addr}");
        use std::io::Write;
        let _ = std::io::stdout().flush();
    })
}

/// `eval export`: the weights as safetensors with the PyTorch peer's names.
fn export_command(args: ExportArgs) -> Result<()> {
    let which = Which::last_if(args.last);
    let detector = Detector::load(&args.checkpoint, which, Some("flex"))?;
    let n = detector::export::export_safetensors(&detector, &args.out)?;
    println!(
        "{}: {n} tensors of {} ({})",
        args.out.display(),
        detector
            .source()
            .map(|p| p.display().to_string())
            .unwrap_or_default(),
        detector
            .config()
            .model
            .net
            .backbone
            .depth
            .torchvision_name()
    );
    Ok(())
}

/// `eval gallery`: a contact sheet of correct and wrong top-1 predictions next to the ground truth.
fn gallery_command(args: GalleryArgs) -> Result<()> {
    let GalleryArgs {
        dataset,
        predictions,
        out,
        max,
    } = args;
    let ds = open_dataset(dataset.as_deref(), 1)?;
    let preds = Predictions::read(&predictions)?;
    let ids: Vec<_> = preds
        .images
        .iter()
        .filter_map(|i| ds.find(&i.id).ok())
        .collect();
    let report = score(
        &ds,
        &Scope::Images("predicted".into(), ids),
        &preds,
        &predictions.display().to_string(),
        &Protocol::paper(),
    )?;
    let opts = GalleryOptions {
        max_per_class: max,
        ..GalleryOptions::default()
    };
    write_png(&out, &gallery(&ds, &report, &opts)?)?;
    println!("{}\ngallery: {}", report.summary_line(), out.display());
    Ok(())
}

/// `eval plot`: plot a run's metrics.jsonl (losses, validation accuracy) as a PNG.
fn plot_command(args: PlotArgs) -> Result<()> {
    let PlotArgs { run, out } = args;
    let metrics = if run.is_dir() {
        RunLayout::new(&run).metrics()
    } else {
        run.clone()
    };
    let curves = plot::read_metrics(&metrics)?;
    let out = out.unwrap_or_else(|| {
        metrics
            .parent()
            .map_or_else(|| PathBuf::from("."), Path::to_path_buf)
            .join(RunLayout::CURVES)
    });
    write_png(&out, &plot::render(&curves, &metrics.display().to_string()))?;
    println!("curves: {}", out.display());
    Ok(())
}
