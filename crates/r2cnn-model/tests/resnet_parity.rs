//! Numeric parity of the ResNet C4 backbone with torchvision, and the checkpoint loader.
//!
//! The reference outputs in `tests/fixtures/` come from `scripts/parity/resnet_reference.py`
//! (torchvision 0.29 / torch 2.15, run once; CI does not need torch). Both sides fill every
//! tensor from the same bit-exact formula (documented in the script and re-implemented
//! below), so no weights are committed: this test writes the formula state dict under
//! torchvision's own key names (listed in the fixture JSON) to a safetensors file, loads it
//! through `load_torchvision` (key remapping included), runs the forward pass and compares.

use std::path::{Path, PathBuf};

use burn::prelude::*;
use burn::tensor::TensorData;
use r2cnn_model::backbone::weights::{WeightsError, load_torchvision};
use r2cnn_model::{ResNetC4Config, ResNetDepth};
use safetensors::tensor::{Dtype, TensorView};

fn fixtures() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures")
}

fn fnv1a32(key: &str) -> u32 {
    key.bytes().fold(0x811C_9DC5u32, |h, b| {
        (h ^ u32::from(b)).wrapping_mul(0x0100_0193)
    })
}

/// The script's `unit`: murmur3 fmix32 over (i·0x9E3779B1 + seed), mapped to [-1, 1).
fn unit(key: &str, n: usize) -> Vec<f64> {
    let seed = fnv1a32(key);
    (0..n)
        .map(|i| {
            let mut x = (i as u32).wrapping_mul(0x9E37_79B1).wrapping_add(seed);
            x ^= x >> 16;
            x = x.wrapping_mul(0x85EB_CA6B);
            x ^= x >> 13;
            x = x.wrapping_mul(0xC2B2_AE35);
            x ^= x >> 16;
            f64::from(x) / 4_294_967_296.0 * 2.0 - 1.0
        })
        .collect()
}

/// The script's `formula`.
fn formula(key: &str, shape: &[usize]) -> Vec<f32> {
    let n = shape.iter().product();
    let f = unit(key, n);
    let map = |g: &dyn Fn(f64) -> f64| f.iter().map(|&v| g(v) as f32).collect::<Vec<f32>>();
    if key == "input" {
        map(&|v| v)
    } else if key.starts_with("fc.") {
        map(&|v| 0.01 * v)
    } else if shape.len() == 4 {
        let fan_in = (shape[1] * shape[2] * shape[3]) as f64;
        let a = (6.0 / fan_in).sqrt();
        map(&|v| a * v)
    } else if key.ends_with("running_mean") {
        map(&|v| 0.1 * v)
    } else if key.ends_with("running_var") {
        map(&|v| 1.0 + 0.25 * v)
    } else if key.ends_with(".weight") {
        map(&|v| 1.0 + 0.2 * v)
    } else if key.ends_with(".bias") {
        map(&|v| 0.1 * v)
    } else {
        panic!("no formula for {key}")
    }
}

struct Reference {
    keys: Vec<(String, Vec<usize>)>,
    input_shape: Vec<usize>,
    output_shape: Vec<usize>,
    output: Vec<f32>,
}

fn reference(name: &str) -> Reference {
    let meta: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(fixtures().join("resnet_parity.json")).unwrap(),
    )
    .unwrap();
    let m = &meta["models"][name];
    let dims = |v: &serde_json::Value| {
        v.as_array()
            .unwrap()
            .iter()
            .map(|d| d.as_u64().unwrap() as usize)
            .collect::<Vec<_>>()
    };
    let keys = m["keys"]
        .as_array()
        .unwrap()
        .iter()
        .map(|kv| (kv[0].as_str().unwrap().to_string(), dims(&kv[1])))
        .collect();
    let bytes = std::fs::read(fixtures().join(format!("{name}_c4.f32"))).unwrap();
    let output = bytes
        .chunks_exact(4)
        .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
        .collect();
    Reference {
        keys,
        input_shape: dims(&meta["input_shape"]),
        output_shape: dims(&m["output_shape"]),
        output,
    }
}

/// Writes the formula state dict for `keys` as safetensors, optionally editing it first.
fn write_checkpoint(keys: &[(String, Vec<usize>)], path: &Path) {
    let data: Vec<(String, Vec<usize>, Vec<u8>)> = keys
        .iter()
        .map(|(k, s)| {
            (
                k.clone(),
                s.clone(),
                formula(k, s).iter().flat_map(|v| v.to_le_bytes()).collect(),
            )
        })
        .collect();
    let views: Vec<(String, TensorView)> = data
        .iter()
        .map(|(k, s, b)| {
            (
                k.clone(),
                TensorView::new(Dtype::F32, s.clone(), b).unwrap(),
            )
        })
        .collect();
    safetensors::serialize_to_file(views, None, path).unwrap();
}

fn run_parity(name: &str, depth: ResNetDepth) {
    let r = reference(name);
    let dir = tempfile::tempdir().unwrap();
    let ckpt = dir.path().join(format!("{name}.safetensors"));
    write_checkpoint(&r.keys, &ckpt);
    let device = Device::flex();
    let backbone = ResNetC4Config::new().with_depth(depth).init(&device);
    let (backbone, report) = load_torchvision(backbone, &ckpt).unwrap();
    // Every key but fc.weight and fc.bias is used.
    assert_eq!(report.loaded, r.keys.len() - 2, "{report:?}");
    let shape: [usize; 4] = r.input_shape.clone().try_into().unwrap();
    let x = Tensor::<4>::from_data(
        TensorData::new(formula("input", &r.input_shape), shape),
        &device,
    );
    let y = backbone.forward(x);
    assert_eq!(y.dims().to_vec(), r.output_shape);
    let got: Vec<f32> = y.into_data().try_to_vec().unwrap();
    let max_ref = r.output.iter().fold(0.0f32, |m, v| m.max(v.abs()));
    let max_err = got
        .iter()
        .zip(&r.output)
        .fold(0.0f32, |m, (a, b)| m.max((a - b).abs()));
    println!("{name}: max |burn − torch| = {max_err:.3e}, max |torch| = {max_ref:.3}");
    // Relative L∞ error against torchvision's output.
    assert!(
        max_err / max_ref < 1e-4,
        "{name}: relative error {}",
        max_err / max_ref
    );
}

#[test]
fn resnet18_c4_matches_torchvision() {
    run_parity("resnet18", ResNetDepth::R18);
}

#[test]
fn resnet50_c4_matches_torchvision() {
    run_parity("resnet50", ResNetDepth::R50);
}

#[test]
fn real_pth_file_loads_by_torchvision_keys() {
    // A torch.save() zip checkpoint with conv1, bn1 and layer2.0.downsample of resnet18.
    let device = Device::flex();
    let backbone = ResNetC4Config::new()
        .with_depth(ResNetDepth::R18)
        .init(&device);
    let err = load_torchvision(backbone, &fixtures().join("resnet18_partial.pth")).unwrap_err();
    // The rest of the backbone is missing, and the message lists it.
    let msg = err.to_string();
    assert!(
        msg.contains("missing") && msg.contains("layer1.0.conv1.weight"),
        "{msg}"
    );
    let WeightsError::Mismatch {
        missing,
        mismatched,
        unexpected,
        ..
    } = err
    else {
        panic!("{msg}")
    };
    assert!(mismatched.is_empty() && unexpected.is_empty());
    // conv1 + 4 bn1 tensors + downsample conv + 4 downsample bn tensors were found; the C4
    // tensors are torchvision's key list minus fc.weight and fc.bias.
    let c4_tensors = reference("resnet18").keys.len() - 2;
    assert_eq!(missing.len(), c4_tensors - 10, "{missing:?}");
}

#[test]
fn wrong_architecture_and_bad_files_are_clear_errors() {
    let r18 = reference("resnet18");
    let dir = tempfile::tempdir().unwrap();
    let ckpt = dir.path().join("r18.safetensors");
    write_checkpoint(&r18.keys, &ckpt);
    let device = Device::flex();
    let r50 = ResNetC4Config::new()
        .with_depth(ResNetDepth::R50)
        .init(&device);
    let msg = load_torchvision(r50, &ckpt).unwrap_err().to_string();
    assert!(msg.contains("does not fit resnet50 C4"), "{msg}");
    assert!(
        msg.contains("with the wrong shape") && msg.contains("layer1.0.conv1.weight"),
        "{msg}"
    );

    let garbage = dir.path().join("broken.pth");
    std::fs::write(&garbage, b"not a checkpoint").unwrap();
    let r18m = ResNetC4Config::new()
        .with_depth(ResNetDepth::R18)
        .init(&device);
    let msg = load_torchvision(r18m, &garbage).unwrap_err().to_string();
    assert!(msg.contains("broken.pth: cannot read checkpoint"), "{msg}");
    let r18m = ResNetC4Config::new()
        .with_depth(ResNetDepth::R18)
        .init(&device);
    let msg = load_torchvision(r18m, &dir.path().join("weights.bin"))
        .unwrap_err()
        .to_string();
    assert!(
        msg.contains("weights.bin: cannot read checkpoint: no such file"),
        "{msg}"
    );
}

/// Max |a − b| / max |b|.
fn rel_linf(a: &[f32], b: &[f32]) -> f32 {
    let max_ref = b.iter().fold(0.0f32, |m, v| m.max(v.abs()));
    a.iter()
        .zip(b)
        .fold(0.0f32, |m, (x, y)| m.max((x - y).abs()))
        / max_ref
}

/// ImageNet weights in backbones of 4 (RGB-D) and 1 (depth) input channels: conv1 is adapted
/// as `weights`' docs say (RGB filters kept, the extra filter their mean; one channel: their
/// sum), so an RGB-D input whose depth is 0 gives torchvision's own output for the RGB
/// input (the fixture, within the parity tolerance), and a depth image `d` gives what the
/// 3-channel network gives for the grey image (d, d, d).
#[test]
fn four_and_one_channel_inputs_keep_torchvision_parity() {
    let r = reference("resnet18");
    let dir = tempfile::tempdir().unwrap();
    let ckpt = dir.path().join("resnet18.safetensors");
    write_checkpoint(&r.keys, &ckpt);
    let device = Device::flex();
    let load = |channels: usize| {
        let b = ResNetC4Config::new()
            .with_depth(ResNetDepth::R18)
            .with_in_channels(channels)
            .init(&device);
        load_torchvision(b, &ckpt).unwrap().0
    };
    let (rgb, rgbd, depth) = (load(3), load(4), load(1));
    let w = |b: &r2cnn_model::ResNetC4| -> Vec<f32> {
        b.conv1.weight.val().into_data().try_to_vec().unwrap()
    };
    let (w3, w4, w1) = (w(&rgb), w(&rgbd), w(&depth));
    assert_eq!(
        (w3.len(), w4.len(), w1.len()),
        (64 * 3 * 49, 64 * 4 * 49, 64 * 49)
    );
    for o in 0..64 {
        for k in 0..49 {
            let c = |ch: usize| w3[(o * 3 + ch) * 49 + k];
            assert_eq!(w4[(o * 4) * 49 + k], c(0));
            assert_eq!(w4[(o * 4 + 1) * 49 + k], c(1));
            assert_eq!(w4[(o * 4 + 2) * 49 + k], c(2));
            let mean = (c(0) + c(1) + c(2)) / 3.0;
            assert!((w4[(o * 4 + 3) * 49 + k] - mean).abs() <= 1e-6 * mean.abs().max(1e-3));
            let sum = c(0) + c(1) + c(2);
            assert!((w1[o * 49 + k] - sum).abs() <= 1e-6 * sum.abs().max(1e-3));
        }
    }

    let [n, c, h, wd]: [usize; 4] = r.input_shape.clone().try_into().unwrap();
    assert_eq!(c, 3);
    let x = formula("input", &r.input_shape);
    let plane = h * wd;
    // RGB-D with a zero depth channel against torchvision's RGB output.
    let mut x4 = Vec::with_capacity(n * 4 * plane);
    for i in 0..n {
        x4.extend_from_slice(&x[i * 3 * plane..(i + 1) * 3 * plane]);
        x4.extend(std::iter::repeat_n(0.0f32, plane));
    }
    let y4: Vec<f32> = rgbd
        .forward(Tensor::from_data(
            TensorData::new(x4, [n, 4, h, wd]),
            &device,
        ))
        .into_data()
        .try_to_vec()
        .unwrap();
    let e = rel_linf(&y4, &r.output);
    assert!(e < 1e-4, "rgbd vs torchvision: {e}");
    // A depth channel that is not zero: conv1 has no bias and its depth filter is the mean of
    // the RGB filters, so (r, g, b, d) gives what the 3-channel network gives for
    // (r + d/3, g + d/3, b + d/3). The depth here is the input's red plane flipped
    // (different from every colour plane), so a wrongly wired channel shows.
    let depth_plane = |i: usize| -> Vec<f32> {
        let mut p = x[i * 3 * plane..i * 3 * plane + plane].to_vec();
        p.reverse();
        p
    };
    let (mut x4, mut shifted) = (Vec::new(), Vec::new());
    for i in 0..n {
        let z = depth_plane(i);
        x4.extend_from_slice(&x[i * 3 * plane..(i + 1) * 3 * plane]);
        x4.extend_from_slice(&z);
        for ch in 0..3 {
            let colour = &x[(i * 3 + ch) * plane..(i * 3 + ch + 1) * plane];
            shifted.extend(colour.iter().zip(&z).map(|(v, d)| v + d / 3.0));
        }
    }
    let forward = |b: &r2cnn_model::ResNetC4, data: Vec<f32>, channels: usize| -> Vec<f32> {
        b.forward(Tensor::from_data(
            TensorData::new(data, [n, channels, h, wd]),
            &device,
        ))
        .into_data()
        .try_to_vec()
        .unwrap()
    };
    let e = rel_linf(&forward(&rgbd, x4, 4), &forward(&rgb, shifted, 3));
    assert!(e < 1e-4, "rgbd with depth vs rgb with depth/3 added: {e}");
    // Depth alone against the 3-channel network on the grey image.
    let d: Vec<f32> = (0..n)
        .flat_map(|i| x[i * 3 * plane..i * 3 * plane + plane].to_vec())
        .collect();
    let grey: Vec<f32> = (0..n)
        .flat_map(|i| d[i * plane..(i + 1) * plane].repeat(3))
        .collect();
    let y1: Vec<f32> = depth
        .forward(Tensor::from_data(
            TensorData::new(d, [n, 1, h, wd]),
            &device,
        ))
        .into_data()
        .try_to_vec()
        .unwrap();
    let y3: Vec<f32> = rgb
        .forward(Tensor::from_data(
            TensorData::new(grey, [n, 3, h, wd]),
            &device,
        ))
        .into_data()
        .try_to_vec()
        .unwrap();
    let e = rel_linf(&y1, &y3);
    assert!(e < 1e-4, "depth vs grey rgb: {e}");
}
