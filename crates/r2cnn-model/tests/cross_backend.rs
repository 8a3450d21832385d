//! The network on every other backend this build has, against flex: the same weights (drawn
//! on the CPU and moved), then `forward_train`'s five losses, the gradient of every trainable
//! parameter after one backward pass, and `forward_infer`'s detections, each within a stated
//! tolerance of flex's. Flex runs the crate's own kernels (`ops`); every other backend runs
//! Burn's ops and the generic paths of the compute seam (`conv2d_columns` / Burn's `conv2d`,
//! RoIAlign by matrix products, Burn's ReLU and pooling), so this is the test of those paths.
//!
//! `cargo test -p r2cnn-model --features ndarray,wgpu cross_backend` (CI runs it on a machine
//! without a GPU, wgpu on Mesa's lavapipe: `R2GRASP_CROSS_DEVICES=ndarray,wgpu:cpu`). The
//! devices compared are `R2GRASP_CROSS_DEVICES` (comma-separated `--device` names), else the
//! CPU backends compiled in besides flex (ndarray; GPUs only when named). The workspace's test
//! build compiles ndarray and wgpu in (see tests/Cargo.toml), so `cargo test --workspace` runs
//! this file too. One test, one seeded stream:
//! Burn's initialiser is one global RNG per backend, which parallel tests would share.
#![cfg(any(
    feature = "ndarray",
    feature = "wgpu",
    feature = "cuda",
    feature = "tch"
))]

mod common;

use burn::module::{ModuleVisitor, Param};
use burn::prelude::*;
use common::{grasps, pattern_input, small_config};
use grasp_geom::rng::SplitMix64;
use r2cnn_model::R2cnn;
use r2cnn_ops::backend::{Adapter, BackendKind, DeviceSpec};

/// Every float parameter's dotted path, its values and (given gradients) its gradient.
struct Params<'a> {
    grads: Option<&'a burn::tensor::Gradients>,
    path: Vec<String>,
    out: Vec<(String, Vec<f32>, Option<Vec<f32>>)>,
}

impl ModuleVisitor for Params<'_> {
    fn enter_module(&mut self, name: &str, _container: &str) {
        self.path.push(name.to_string());
    }
    fn exit_module(&mut self, _name: &str, _container: &str) {
        self.path.pop();
    }
    fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
        let v = param.val();
        let grad = self
            .grads
            .and_then(|g| v.grad(g))
            .map(|g| g.into_data().try_to_vec::<f32>().unwrap());
        let values = v.into_data().try_to_vec::<f32>().unwrap();
        self.out.push((self.path.join("."), values, grad));
    }
}

type ParamDump = Vec<(String, Vec<f32>, Option<Vec<f32>>)>;

fn params(model: &R2cnn, grads: Option<&burn::tensor::Gradients>) -> ParamDump {
    let mut p = Params {
        grads,
        path: Vec::new(),
        out: Vec::new(),
    };
    model.visit(&mut p);
    p.out
}

/// What one backend computes from the seeded network and the pattern input.
struct Run {
    weights: ParamDump,
    losses: Vec<(&'static str, f64)>,
    grads: ParamDump,
    /// The top detections: (score, cx, cy, w, h, angle in degrees).
    detections: Vec<[f64; 6]>,
}

const SEED: u64 = 11;
const TOP: usize = 5;

fn run_on(spec: DeviceSpec) -> Run {
    let plain = spec
        .device(0)
        .unwrap_or_else(|e| panic!("opening {spec}: {e}"));
    let device = plain.clone().autodiff();
    // Weights are drawn on the CPU (flex's stream, seeded) and moved to the device.
    Device::flex().seed(SEED);
    let model = small_config().init_on_host(&device);
    let weights = params(&model, None);
    let losses = model.forward_train(pattern_input(&device), &[grasps()], &mut SplitMix64::new(0));
    let values = losses.values();
    let g = losses.total().backward();
    let grads = params(&model, Some(&g));
    let infer = model.valid();
    let detections = infer
        .forward_infer(pattern_input(&plain))
        .into_iter()
        .take(TOP)
        .map(|d| {
            let r = d.rect;
            [d.score, r.cx, r.cy, r.w, r.h, r.angle.degrees()]
        })
        .collect();
    Run {
        weights,
        losses: values,
        grads,
        detections,
    }
}

fn devices() -> Vec<DeviceSpec> {
    match std::env::var("R2GRASP_CROSS_DEVICES") {
        Ok(list) if !list.trim().is_empty() => list
            .split(',')
            .map(|s| s.trim().parse().unwrap_or_else(|e| panic!("{e}")))
            .collect(),
        // Unset: the CPU backends compiled in (ndarray, libtorch's CPU), which every machine
        // has. A GPU backend is compared only when named: the workspace's test build compiles
        // wgpu in, and a machine without a Vulkan driver must still pass the README's test
        // command. CI names `wgpu:cpu` (lavapipe).
        _ => {
            let cpu: Vec<DeviceSpec> = BackendKind::ALL
                .into_iter()
                .filter(|k| *k != BackendKind::Flex && k.compiled_in())
                .map(DeviceSpec::of)
                .filter(DeviceSpec::is_host_cpu)
                .collect();
            let gpu: Vec<&str> = BackendKind::ALL
                .into_iter()
                .filter(|k| k.compiled_in() && !DeviceSpec::of(*k).is_host_cpu())
                .map(BackendKind::name)
                .collect();
            if !gpu.is_empty() {
                println!(
                    "compiled in but not compared: {} (name devices in R2GRASP_CROSS_DEVICES, \
                     e.g. ndarray,wgpu:cpu)",
                    gpu.join(", ")
                );
            }
            cpu
        }
    }
}

/// ‖a − b‖ / ‖b‖ (0 for two zero vectors).
fn rel_l2(a: &[f32], b: &[f32]) -> f64 {
    let (mut d, mut n) = (0f64, 0f64);
    for (x, y) in a.iter().zip(b) {
        d += (f64::from(*x) - f64::from(*y)).powi(2);
        n += f64::from(*y).powi(2);
    }
    if n == 0.0 { d.sqrt() } else { (d / n).sqrt() }
}

// Tolerances. f32 everywhere; the backends sum in different orders (flex's shifted-tap
// convolutions against im2col or implicit GEMM, RoIAlign's sparse taps against matrix
// products), so agreement is to rounding, amplified through ResNet-18's depth. On the CPU
// backends (ndarray, wgpu on a CPU adapter) rounding is all there is: measured here (ResNet-18,
// 128 px, 2026-12-17) every loss within 1e-7 relative and every gradient within 7e-7
// relative L2 of flex's, so the limits below leave two orders of magnitude. A GPU may
// reorder more (fused kernels, tensor cores), so it is held to issue 15's targets: the RPN
// losses within 1e-3, the head's and the total within 1e-2.
struct Tolerance {
    rpn_loss: f64,
    head_loss: f64,
    grad: f64,
}

fn tolerance(spec: DeviceSpec) -> Tolerance {
    let cpu = spec.is_host_cpu() || spec.adapter == Adapter::Cpu;
    if cpu {
        Tolerance {
            rpn_loss: 1e-5,
            head_loss: 1e-5,
            grad: 1e-4,
        }
    } else {
        Tolerance {
            rpn_loss: 1e-3,
            head_loss: 1e-2,
            grad: 1e-2,
        }
    }
}

#[test]
fn cross_backend_losses_gradients_and_detections_match_flex() {
    let flex = run_on(DeviceSpec::FLEX);
    let others = devices();
    assert!(!others.is_empty(), "no backend besides flex to compare");
    for spec in others {
        println!("== {spec}");
        let other = run_on(spec);
        let tol = tolerance(spec);
        // 1. The same network: weights drawn on the CPU are bit-identical after the move.
        assert_eq!(other.weights.len(), flex.weights.len());
        for ((pa, a, _), (pb, b, _)) in other.weights.iter().zip(&flex.weights) {
            assert_eq!(pa, pb);
            assert!(
                a == b,
                "{spec}: weights of {pa} differ from flex's after the move"
            );
        }
        // 2. The five losses and their total.
        let total = |l: &[(&str, f64)]| l.iter().map(|(_, v)| v).sum::<f64>();
        for ((name, v), (_, f)) in other.losses.iter().zip(&flex.losses) {
            let rel = (v - f).abs() / f.abs().max(1e-6);
            let tol = if name.starts_with("rpn") {
                tol.rpn_loss
            } else {
                tol.head_loss
            };
            println!("{name}: {v:.8} vs flex {f:.8} (rel {rel:.2e}, tol {tol:.0e})");
            assert!(
                v.is_finite() && rel <= tol,
                "{spec}: {name} {v} vs flex {f}"
            );
        }
        let (t, tf) = (total(&other.losses), total(&flex.losses));
        assert!(
            (t - tf).abs() <= tol.head_loss * tf.abs(),
            "{spec}: total {t} vs flex {tf}"
        );
        // 3. Gradients: the same parameters get one, each within the tolerance.
        let mut worst = (0.0, String::new());
        let mut with_grad = 0;
        for ((path, _, g), (_, _, gf)) in other.grads.iter().zip(&flex.grads) {
            match (g, gf) {
                (Some(g), Some(gf)) => {
                    let r = rel_l2(g, gf);
                    assert!(g.iter().all(|x| x.is_finite()), "{spec}: {path} gradient");
                    if r > worst.0 {
                        worst = (r, path.clone());
                    }
                    with_grad += 1;
                }
                (None, None) => {}
                (g, _) => panic!(
                    "{spec}: {path} has a gradient on {} only",
                    if g.is_some() {
                        spec.to_string()
                    } else {
                        "flex".into()
                    }
                ),
            }
        }
        println!(
            "{with_grad} gradients; worst relative L2 {:.2e} ({}), tol {:.0e}",
            worst.0, worst.1, tol.grad
        );
        // ResNet-18 C4 with layer1 and the stem frozen: 28 trainable tensors (model.rs).
        assert_eq!(with_grad, 28, "{spec}: trainable tensors with a gradient");
        assert!(
            worst.0 <= tol.grad,
            "{spec}: gradient of {} off by {:.2e}",
            worst.1,
            worst.0
        );
        // 4. Detections: the same top grasps, in the same order.
        assert_eq!(
            other.detections.len(),
            flex.detections.len(),
            "{spec}: detections"
        );
        assert!(!flex.detections.is_empty());
        for (k, (d, f)) in other.detections.iter().zip(&flex.detections).enumerate() {
            println!("#{k}: {d:.4?}\n    flex {f:.4?}");
            assert!((d[0] - f[0]).abs() <= 1e-3, "{spec}: score #{k}");
            for j in 1..5 {
                assert!(
                    (d[j] - f[j]).abs() <= 0.05,
                    "{spec}: detection #{k} {d:?} vs {f:?}"
                );
            }
            let da = (d[5] - f[5]).rem_euclid(180.0);
            assert!(
                da.min(180.0 - da) <= 0.1,
                "{spec}: angle #{k} {d:?} vs {f:?}"
            );
        }
    }
}

/// An adapter this machine lacks is one error line naming the device and what to do, not
/// cubecl's panic ("No Virtual GPU device found" from inside the runtime).
#[cfg(feature = "wgpu")]
#[test]
fn cross_backend_a_missing_wgpu_adapter_is_an_error_not_a_panic() {
    let spec: DeviceSpec = "wgpu:virtual:7".parse().unwrap();
    let e = spec.device(0).unwrap_err();
    println!("{e}");
    assert!(e.starts_with("device `wgpu:virtual:7`: "), "{e}");
    assert!(e.contains("No Virtual GPU device found"), "{e}");
    assert!(e.contains("--device wgpu:cpu"), "{e}");
    assert!(!e.contains('\n'), "{e}");
}
