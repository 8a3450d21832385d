//! `cornell-data`: inspect a Cornell or Jacquard dataset, generate a synthetic one, draw labels.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{Context, Result, bail};
use clap::{Parser, Subcommand};
use cornell_data::augment::{AugmentKey, TestTransform, TrainAugment};
use cornell_data::depth::{InputKind, prepare_depth};
use cornell_data::draw::{NEGATIVE, POSITIVE, depth_picture, draw_grasp, grid};
use cornell_data::import::{ImportOptions, Source};
use cornell_data::split::{Folds, SplitConfig, SplitKind};
use cornell_data::split_file::SplitFile;
use cornell_data::synth::SynthConfig;
use cornell_data::z_file::read_z_file;
use cornell_data::{DatasetFormat, GraspDataset, OpenOptions, embedded_dataset_dir};

#[derive(Parser)]
#[command(
    name = "cornell-data",
    version,
    about = "Cornell and Jacquard grasp dataset tools for r2grasp"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

/// The folds of a dataset: `--split`, `--z`, `--seed`, `--folds`.
#[derive(clap::Args)]
struct FoldArgs {
    /// image or object.
    #[arg(long, default_value = "image", value_parser = ["image", "object"])]
    split: String,
    /// z.txt (image → object). Default: DATASET/z.txt when it exists.
    #[arg(long)]
    z: Option<PathBuf>,
    /// Shuffle seed of the split.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Number of folds.
    #[arg(long, default_value_t = 5)]
    folds: usize,
}

#[derive(Subcommand)]
enum Command {
    /// Count images, rectangles, dropped NaN rectangles and objects, and show the folds.
    Inspect {
        /// Dataset folder (Cornell: release layout 01..10 or flat; Jacquard: object folders,
        /// or part folders of them). Default: the embedded data/cornell-synth.
        #[arg(long)]
        dataset: Option<PathBuf>,
        /// Dataset format: auto (detected from the file names), cornell or jacquard.
        #[arg(long, default_value = "auto")]
        format: DatasetFormat,
        /// The split to show the fold sizes of.
        #[command(flatten)]
        folds: FoldArgs,
        /// Also decode every image fully (catches truncated PNGs).
        #[arg(long)]
        verify: bool,
    },
    /// Write the fold of every image to a split file, for `train --splits FILE` (and eval):
    /// the same folds on any machine, whatever later changes the split code.
    Split {
        /// Dataset folder. Default: the embedded data/cornell-synth.
        #[arg(long)]
        dataset: Option<PathBuf>,
        /// Dataset format: auto, cornell or jacquard.
        #[arg(long, default_value = "auto")]
        format: DatasetFormat,
        /// The folds to write (--seed: the run.seed of the runs that are to use them).
        #[command(flatten)]
        folds: FoldArgs,
        /// Instead of folds: a named protocol of other code, written as two folds (fold 1
        /// held out, fold 2 training; train with --splits FILE --fold 1). grconvnet-image /
        /// grconvnet-object: the 90/10 split of GR-ConvNet's code with and without
        /// --ds-shuffle (docs/data.md).
        #[arg(long, value_parser = ["grconvnet-image", "grconvnet-object"])]
        protocol: Option<String>,
        /// With --protocol: that code's --random-seed (NumPy's seed of the shuffle).
        #[arg(long, default_value_t = 123, requires = "protocol")]
        random_seed: u32,
        /// With --protocol: that code's --split, the training fraction.
        #[arg(long, default_value_t = 0.9, requires = "protocol")]
        train_fraction: f64,
        /// With --protocol: that code's --ds-rotate, the fraction the sorted file list is
        /// rotated by first.
        #[arg(long, default_value_t = 0.0, requires = "protocol")]
        ds_rotate: f64,
        /// The split file to write (JSON).
        #[arg(long)]
        write: PathBuf,
    },
    /// Every labelled rectangle as a gripper pose in metres (JSON on stdout): the camera-frame
    /// centre, rotation and quaternion, the opening width and jaw size, the depth it came
    /// from, the base-frame pose when the camera has extrinsics, and whether a gripper fits.
    /// Reads each image's depth (float32 metres, or 16-bit units times the camera's
    /// depth_unit); checks a dataset's labels in millimetres.
    Pose {
        /// Dataset folder. Default: the embedded data/cornell-synth.
        #[arg(long)]
        dataset: Option<PathBuf>,
        /// Dataset format: auto, cornell or jacquard.
        #[arg(long, default_value = "auto")]
        format: DatasetFormat,
        /// The camera: ROS CameraInfo .yaml, RealSense intrinsics .json or r2grasp .toml.
        /// Default: DATASET/camera.toml when the dataset has one (`cornell-data synth` writes
        /// the camera its scenes were rendered through there).
        #[arg(long)]
        camera: Option<PathBuf>,
        /// A gripper TOML (max_opening, jaw_width, finger_depth in metres): flags grasps it
        /// cannot open to.
        #[arg(long)]
        gripper: Option<PathBuf>,
        /// Approach against the fitted surface normal instead of along the optical axis.
        #[arg(long)]
        normal: bool,
        /// Only this image (its name).
        #[arg(long)]
        id: Option<String>,
    },
    /// Label grasps in a browser: serves a labelling page for the dataset's images (draw,
    /// move, rotate, mark positive or negative, save into the dataset's label files), with a
    /// trained model's suggestions (--checkpoint) and a predictions file's review
    /// (--predictions). Saves are atomic, keep NAME.prev, and refuse files that changed on
    /// disk since they were loaded. Open the printed address; Ctrl-C stops it.
    Label {
        /// Dataset folder (Cornell or Jacquard; images without label files yet are listed
        /// unlabelled). Default: the embedded data/cornell-synth — give your own to keep edits.
        #[arg(long)]
        dataset: Option<PathBuf>,
        /// Dataset format: auto, cornell or jacquard.
        #[arg(long, default_value = "auto")]
        format: DatasetFormat,
        /// A trained run (or .ckpt) whose best grasps are offered as suggestions.
        #[arg(long)]
        checkpoint: Option<PathBuf>,
        /// Suggestions per image.
        #[arg(long, default_value_t = 5)]
        top: usize,
        /// The suggestions model's device (flex, the default; others as `eval --device`).
        #[arg(long)]
        device: Option<String>,
        /// A predictions file (`eval run`'s predictions.json) to review against the labels.
        #[arg(long)]
        predictions: Option<PathBuf>,
        /// Address to listen on.
        #[arg(long, default_value = "127.0.0.1:8090")]
        listen: std::net::SocketAddr,
        /// Listen on a non-loopback address too (anyone who reaches it can edit the labels).
        #[arg(long)]
        allow_remote: bool,
        /// Largest request body, bytes.
        #[arg(long, default_value_t = 1 << 20)]
        max_body_bytes: usize,
    },
    /// Write a synthetic dataset in the exact Cornell (or Jacquard) format.
    Synth {
        /// cornell (release layout, 640x480, with z.txt) or jacquard (object folders of
        /// N_ID_* files, --size square images).
        #[arg(long, default_value = "cornell")]
        format: DatasetFormat,
        /// Image side of the jacquard format (Jacquard's is 1024).
        #[arg(long, default_value_t = 1024)]
        size: u32,
        /// Output folder (created; must be empty).
        #[arg(long)]
        out: PathBuf,
        /// Number of images.
        #[arg(long, default_value_t = 40)]
        images: usize,
        /// Seed.
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Consecutive images per object.
        #[arg(long, default_value_t = 4)]
        poses_per_object: usize,
    },
    /// Draw an image's ground-truth rectangles (opening edges red, jaws green; negatives
    /// orange/grey), or K augmented copies of it in a grid.
    Show {
        /// Dataset folder. Default: the embedded data/cornell-synth.
        #[arg(long)]
        dataset: Option<PathBuf>,
        /// Dataset format: auto, cornell or jacquard.
        #[arg(long, default_value = "auto")]
        format: DatasetFormat,
        /// Image name: Cornell's pcdNNNN, Jacquard's N_ID (the prefix of its files).
        #[arg(long)]
        id: String,
        /// Draw K training-augmented copies (plus the test-time crop first) instead of the original.
        #[arg(long)]
        augment: Option<usize>,
        /// Seed of the augmentation.
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Centre crop of --augment (data.crop; the paper's 320 for Cornell).
        #[arg(long, default_value_t = 320)]
        crop: u32,
        /// Training padding of --augment (data.pad).
        #[arg(long, default_value_t = 50)]
        pad: u32,
        /// Largest training shift of --augment (data.max_shift).
        #[arg(long, default_value_t = 50)]
        max_shift: u32,
        /// Leave out the negatives.
        #[arg(long)]
        no_negatives: bool,
        /// What a network of this input reads: rgb (the colour image), or rgd / rgbd / depth
        /// (the prepared depth drawn beside the colour, near bright; holes filled, ±3 std).
        #[arg(long, default_value = "rgb")]
        input: InputKind,
        /// Output PNG.
        #[arg(long)]
        out: PathBuf,
    },
    /// Import labels from another tool into a new dataset in the Cornell layout (flat
    /// pcdNNNN* files, z.txt when objects are known, sources.tsv naming each image's source).
    /// Everything is parsed and checked before anything is written.
    Import {
        /// The label format: csv (image,x,y,w,h,angle_deg[,label] rows), dota (a folder of
        /// NAME.txt), cvat (CVAT for images 1.1 XML), labelme (a JSON file or a folder of
        /// them), jacquard (a Jacquard dataset folder, given as --images), images (no labels:
        /// every photo of --images and its subfolders, written unlabelled for `label`).
        #[arg(long)]
        from: Source,
        /// The folder the labels' image names are relative to (jacquard: the dataset).
        #[arg(long)]
        images: PathBuf,
        /// The label file or folder (not for jacquard or images).
        #[arg(long)]
        labels: Option<PathBuf>,
        /// A folder of NAME.tiff depth images (float32 metres), one per image NAME.png.
        #[arg(long)]
        depth: Option<PathBuf>,
        /// A CSV of image,object rows naming each image's object (for object-wise splits).
        #[arg(long)]
        objects: Option<PathBuf>,
        /// The new dataset folder (absent or empty).
        #[arg(long)]
        out: PathBuf,
    },
    /// Write a dataset in another layout: jacquard (object folders of N_ID_* files; the
    /// negative rectangles are left out, as Jacquard has none).
    Export {
        /// Dataset folder. Default: the embedded data/cornell-synth.
        #[arg(long)]
        dataset: Option<PathBuf>,
        /// Dataset format of --dataset: auto, cornell or jacquard.
        #[arg(long, default_value = "auto")]
        format: DatasetFormat,
        /// The layout to write.
        #[arg(long, value_parser = ["jacquard"])]
        to: String,
        /// The new folder (absent or empty).
        #[arg(long)]
        out: PathBuf,
    },
}

/// One image's labelled rectangles with their metric poses (`cornell-data pose`).
fn pose_json(
    s: &cornell_data::GraspSample,
    camera: &grasp_geom::Camera,
    approach: grasp_geom::Approach,
    gripper: Option<&grasp_geom::Gripper>,
) -> Result<serde_json::Value> {
    camera
        .check_size(s.width, s.height)
        .with_context(|| format!("{}", s.files.image.display()))?;
    let path = s.files.depth.as_deref().with_context(|| {
        format!(
            "{}: no depth image beside it (the pose reads one for every image)",
            s.files.image.display()
        )
    })?;
    let depth = cornell_data::depth_file::read_depth(path, camera.depth_unit)?;
    let map = grasp_geom::DepthMap {
        width: depth.width,
        height: depth.height,
        metres: &depth.data,
    };
    let rects = s
        .positives
        .iter()
        .map(|r| (r, true))
        .chain(s.negatives.iter().map(|r| (r, false)));
    let mut grasps = Vec::new();
    for (r, positive) in rects {
        let mut g = serde_json::json!({
            "x": r.cx, "y": r.cy, "w": r.w, "h": r.h, "angle_deg": r.angle.degrees(),
            "positive": positive,
        });
        let pose = grasp_geom::grasp_pose(r, &map, camera, approach, gripper);
        g.as_object_mut()
            .expect("an object")
            .extend(cornell_data::pose_json::PoseFields::of(&pose).to_map());
        grasps.push(g);
    }
    Ok(serde_json::json!({"id": s.name, "grasps": grasps}))
}

fn open(
    dataset: Option<PathBuf>,
    z: Option<PathBuf>,
    format: DatasetFormat,
) -> Result<GraspDataset> {
    let dir = dataset.unwrap_or_else(embedded_dataset_dir);
    if let Some(z) = &z {
        // Parse first so a bad z.txt is reported on its own.
        read_z_file(z)?;
    }
    Ok(GraspDataset::open(
        &dir,
        &OpenOptions {
            z_file: z,
            format,
            ..Default::default()
        },
    )?)
}

fn inspect(
    ds: &GraspDataset,
    split: SplitKind,
    seed: u64,
    folds: usize,
    verify: bool,
) -> Result<()> {
    let s = ds.stats();
    println!("dataset: {}", ds.root().display());
    println!("format: {}", ds.format().name());
    println!("layout: {}", ds.layout());
    println!("images: {}", s.images);
    println!("positive rectangles: {}", s.positives);
    println!("negative rectangles: {}", s.negatives);
    println!(
        "dropped NaN rectangles: {} positive, {} negative",
        s.dropped_nan_pos, s.dropped_nan_neg
    );
    for x in ds
        .samples()
        .iter()
        .filter(|x| x.dropped_nan_pos + x.dropped_nan_neg > 0)
    {
        println!(
            "  {}: {} positive, {} negative dropped",
            x.name, x.dropped_nan_pos, x.dropped_nan_neg
        );
    }
    println!("depth images: {}", s.with_depth);
    match (s.objects, ds.z_path()) {
        (Some(n), Some(p)) => println!("objects: {n} (from {})", p.display()),
        (Some(n), None) => println!("objects: {n} (one per folder)"),
        _ => println!("objects: unknown (no z.txt)"),
    }
    let f = Folds::new(
        &ds.ids(),
        ds.objects(),
        SplitConfig {
            kind: split,
            num_folds: folds,
            seed,
        },
    )?;
    for w in f.warnings() {
        eprintln!("warning: {w}");
    }
    let sizes: Vec<String> = f.fold_sizes().iter().map(usize::to_string).collect();
    println!(
        "{split}-wise folds (seed {seed}, numbered 1..{folds}): {} images",
        sizes.join(" / ")
    );
    if verify {
        ds.verify_images()?;
        println!("verified: all {} images decode", s.images);
    }
    Ok(())
}

/// What `show` draws.
struct ShowOptions {
    augment: Option<usize>,
    seed: u64,
    crop: u32,
    pad: u32,
    max_shift: u32,
    negatives: bool,
    input: InputKind,
}

fn show(ds: &GraspDataset, id: &str, opts: &ShowOptions, out: &Path) -> Result<()> {
    let ShowOptions {
        augment,
        seed,
        crop,
        pad,
        max_shift,
        negatives,
        input,
    } = *opts;
    let id = ds.find(id)?;
    let sample = ds.get(id)?;
    let img = sample.load_image()?;
    let depth = sample
        .depth_for(input)?
        .map(|d| {
            prepare_depth(
                &d,
                sample.files.depth.as_deref().unwrap_or(&sample.files.image),
            )
        })
        .transpose()?;
    let none = Vec::new();
    let neg = if negatives { &sample.negatives } else { &none };
    let paint =
        |mut img: image::RgbImage, pos: &[grasp_geom::GraspRect], neg: &[grasp_geom::GraspRect]| {
            for r in neg {
                draw_grasp(&mut img, r, NEGATIVE);
            }
            for r in pos {
                draw_grasp(&mut img, r, POSITIVE);
            }
            img
        };
    // One tile: the colour image, and beside it the depth with the same rectangles.
    let tile = |colour: image::RgbImage,
                depth: Option<&cornell_data::DepthImage>,
                pos: &[grasp_geom::GraspRect],
                neg: &[grasp_geom::GraspRect]| {
        let c = paint(colour, pos, neg);
        match depth {
            Some(d) => grid(&[c, paint(depth_picture(d), pos, neg)], 2),
            None => c,
        }
    };
    let picture = match augment {
        None => tile(img, depth.as_ref(), &sample.positives, neg),
        Some(0) => bail!("--augment needs at least 1 copy"),
        Some(k) => {
            let aug = TrainAugment {
                crop,
                pad,
                max_shift,
                ..TrainAugment::default()
            };
            let test = TestTransform {
                crop,
                ..TestTransform::default()
            };
            let test =
                test.transform()
                    .apply_with_depth(&img, depth.as_ref(), &sample.positives, neg)?;
            let mut tiles = vec![tile(
                test.image,
                test.depth.as_ref(),
                &test.positives,
                &test.negatives,
            )];
            for copy in 0..k {
                let key = AugmentKey {
                    seed,
                    epoch: 0,
                    image: id,
                    copy,
                };
                let a = aug.apply_with_depth(key, &img, depth.as_ref(), &sample.positives, neg)?;
                tiles.push(tile(a.image, a.depth.as_ref(), &a.positives, &a.negatives));
            }
            let cols = (tiles.len() as f64).sqrt().ceil() as usize;
            grid(&tiles, cols)
        }
    };
    picture
        .save(out)
        .with_context(|| format!("writing {}", out.display()))?;
    println!(
        "wrote {} ({}x{})",
        out.display(),
        picture.width(),
        picture.height()
    );
    Ok(())
}

fn run(cli: Cli) -> Result<()> {
    match cli.command {
        Command::Inspect {
            dataset,
            format,
            folds:
                FoldArgs {
                    split,
                    z,
                    seed,
                    folds,
                },
            verify,
        } => {
            let ds = open(dataset, z, format)?;
            inspect(&ds, split.parse()?, seed, folds, verify)
        }
        Command::Split {
            dataset,
            format,
            folds:
                FoldArgs {
                    split,
                    z,
                    seed,
                    folds,
                },
            protocol,
            random_seed,
            train_fraction,
            ds_rotate,
            write,
        } => {
            let ds = open(dataset, z, format)?;
            if let Some(name) = protocol {
                use cornell_data::grconvnet_split::{GrConvNet, GrConvNetOptions, grconvnet_split};
                let variant = GrConvNet::from_name(&name).expect("clap checks the name");
                let file = grconvnet_split(
                    &ds,
                    variant,
                    GrConvNetOptions {
                        train_fraction,
                        seed: random_seed,
                        rotate: ds_rotate,
                    },
                )?;
                file.write(&write)?;
                let held = file.folds.values().filter(|&&f| f == 1).count();
                println!(
                    "wrote {} ({name}: {held} of {} images held out as fold 1, the rest fold 2; \
                     train with --splits {} --fold 1)",
                    write.display(),
                    ds.samples().len(),
                    write.display()
                );
                return Ok(());
            }
            let config = SplitConfig {
                kind: split.parse()?,
                num_folds: folds,
                seed,
            };
            let made = Folds::new(&ds.ids(), ds.objects(), config)?;
            for w in made.warnings() {
                eprintln!("warning: {w}");
            }
            SplitFile::of(&ds, &made).write(&write)?;
            println!(
                "wrote {} ({split}-wise, seed {seed}: {} images in folds of {})",
                write.display(),
                ds.samples().len(),
                made.fold_sizes()
                    .iter()
                    .map(ToString::to_string)
                    .collect::<Vec<_>>()
                    .join(" / ")
            );
            Ok(())
        }
        Command::Label {
            dataset,
            format,
            checkpoint,
            top,
            device,
            predictions,
            listen,
            allow_remote,
            max_body_bytes,
        } => {
            let dir = dataset.unwrap_or_else(embedded_dataset_dir);
            let store = labeller::LabelStore::open(&dir, format)?;
            let suggester = checkpoint
                .as_deref()
                .map(|c| labeller::suggest::Suggester::open(c, top, device.as_deref()))
                .transpose()?;
            let review = predictions
                .as_deref()
                .map(labeller::review::Review::open)
                .transpose()?;
            let images = store.images().len();
            let opts = labeller::LabelOptions {
                listen,
                allow_remote,
                max_body_bytes,
            };
            labeller::serve(
                labeller::Labeller {
                    store,
                    suggester,
                    review,
                },
                opts,
                |addr| {
                    println!(
                        "labelling {images} images of {} at http://{addr}/ (Ctrl-C stops)",
                        dir.display()
                    );
                },
            )
        }
        Command::Pose {
            dataset,
            format,
            camera,
            gripper,
            normal,
            id,
        } => {
            let ds = open(dataset, None, format)?;
            let camera = match camera {
                Some(c) => c,
                None => {
                    let beside = ds.root().join(cornell_data::synth::CAMERA_FILE);
                    if !beside.is_file() {
                        bail!(
                            "{} has no {}: give the camera with --camera FILE",
                            ds.root().display(),
                            cornell_data::synth::CAMERA_FILE
                        );
                    }
                    beside
                }
            };
            let cam = cornell_data::camera_file::read_camera(&camera)?;
            let grip = gripper
                .as_deref()
                .map(cornell_data::camera_file::read_gripper)
                .transpose()?;
            let approach = if normal {
                grasp_geom::Approach::SurfaceNormal
            } else {
                grasp_geom::Approach::OpticalAxis
            };
            let samples: Vec<&cornell_data::GraspSample> = match &id {
                Some(name) => vec![ds.get(ds.find(name)?)?],
                None => ds.samples().iter().collect(),
            };
            let mut images = Vec::new();
            for s in samples {
                images.push(pose_json(s, &cam, approach, grip.as_ref())?);
            }
            let out = serde_json::json!({
                "camera": camera.display().to_string(),
                "approach": if normal { "surface normal" } else { "optical axis" },
                "images": images,
            });
            println!("{}", serde_json::to_string_pretty(&out)?);
            Ok(())
        }
        Command::Synth {
            format,
            size,
            out,
            images,
            seed,
            poses_per_object,
        } => {
            if poses_per_object == 0 {
                bail!("--poses-per-object must be at least 1");
            }
            let config = SynthConfig {
                images,
                seed,
                poses_per_object,
            };
            let Some(writer) = format.format() else {
                bail!(
                    "--format is one of {}, not auto",
                    cornell_data::format::FORMATS
                        .iter()
                        .map(|f| f.name())
                        .collect::<Vec<_>>()
                        .join(", ")
                );
            };
            let s = writer.synthesize(&config, size, &out)?;
            println!(
                "wrote {} images of {} objects ({} positive, {} negative rectangles) to {} ({format} format)",
                s.images,
                s.objects,
                s.positives,
                s.negatives,
                out.display()
            );
            Ok(())
        }
        Command::Import {
            from,
            images,
            labels,
            depth,
            objects,
            out,
        } => {
            let read = cornell_data::import::read(&ImportOptions {
                from,
                images,
                labels,
                depth,
                objects,
            })?;
            let s = if from == Source::Images {
                cornell_data::import::write_cornell_unlabelled(read, &out)?
            } else {
                cornell_data::import::write_cornell(read, &out)?
            };
            for skipped in &s.skipped {
                eprintln!("warning: left out {skipped}");
            }
            println!(
                "wrote {} images ({} positive, {} negative rectangles{}) to {} (Cornell layout)",
                s.images,
                s.positives,
                s.negatives,
                s.objects
                    .map_or_else(String::new, |n| format!(", {n} objects")),
                out.display()
            );
            Ok(())
        }
        Command::Export {
            dataset,
            format,
            to: _,
            out,
        } => {
            let ds = open(dataset, None, format)?;
            let s = cornell_data::import::export::export_jacquard(&ds, &out)?;
            println!(
                "wrote {} images of {} objects ({} positive rectangles) to {} (Jacquard layout)",
                s.images,
                s.objects,
                s.positives,
                out.display()
            );
            if s.dropped_negatives > 0 {
                eprintln!(
                    "warning: left out {} negative rectangles (Jacquard has no negative labels)",
                    s.dropped_negatives
                );
            }
            Ok(())
        }
        Command::Show {
            dataset,
            format,
            id,
            augment,
            seed,
            crop,
            pad,
            max_shift,
            no_negatives,
            input,
            out,
        } => {
            let ds = open(dataset, None, format)?;
            let opts = ShowOptions {
                augment,
                seed,
                crop,
                pad,
                max_shift,
                negatives: !no_negatives,
                input,
            };
            show(&ds, &id, &opts, &out)
        }
    }
}

fn main() -> ExitCode {
    // `cornell-data inspect | head`: end quietly when the reader goes away.
    sigpipe::reset();
    match run(Cli::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            // One line: the cause chain.
            let chain: Vec<String> = e.chain().map(ToString::to_string).collect();
            eprintln!("error: {}", chain.join(": "));
            ExitCode::FAILURE
        }
    }
}
