//! SGD with momentum and weight decay, PyTorch's `torch.optim.SGD` update (nesterov off):
//!
//! ```text
//! g ← g + λ·p                      (weight decay λ)
//! v ← g               on the first step,
//! v ← μ·v + (1 − τ)·g afterwards   (momentum μ, dampening τ)
//! p ← p − lr·v
//! ```
//!
//! Burn's `Sgd` computes the same update as six tensor operations, one pass over memory each
//! and one more parameter-sized buffer at a time (120 MB for the RoI head's `fc1`, the
//! largest tensor of the network). This one makes two passes with
//! [`r2cnn_ops::scale_add`]: the update `u = μ·v + (1 − τ)·g + λ(1 − τ)·p` into the
//! velocity's buffer (the gradient's on the first step), then `p − lr·u` into the parameter's
//! — in place on flex, so a step needs no memory beyond parameters, gradients and velocities
//! and allocates nothing when it owns them; the elements are computed in the composed order,
//! so the values are bit for bit the composed arithmetic's (ResNet-50 training step at batch
//! 1: the optimiser 0.19–0.20 → 0.05 s). The state is recorded under the names Burn's
//! `SgdState` uses (`momentum.velocity`), so checkpoints of either load into the other.

use burn::optim::{LearningRate, ModuleOptimizer, Optimizer, RecordState, StateSink, StateSource};
use burn::prelude::*;
use r2cnn_ops::scale_add;

/// Settings of [`Sgd`]; zero turns a term off.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SgdSettings {
    /// Momentum μ.
    pub momentum: f64,
    /// Dampening τ of the momentum (PyTorch's default 0).
    pub dampening: f64,
    /// Weight decay λ (L2 penalty added to the gradient).
    pub weight_decay: f64,
}

impl SgdSettings {
    /// The optimiser over a whole module, ready for `step(lr, module, grads)`.
    pub fn init(self) -> ModuleOptimizer {
        ModuleOptimizer::from(Sgd { settings: self })
    }
}

/// The per-parameter update (see the module docs); use it through [`SgdSettings::init`].
#[derive(Debug, Clone)]
pub struct Sgd {
    settings: SgdSettings,
}

/// Per-parameter state: the velocity, once a step with momentum has run.
#[derive(Clone)]
pub struct SgdState<const D: usize> {
    /// `v` of the update.
    pub velocity: Option<Tensor<D>>,
}

/// The leaf name of Burn's `SgdState { momentum: MomentumState { velocity } }`.
const VELOCITY: &str = "momentum.velocity";

impl<const D: usize> RecordState for SgdState<D> {
    fn state_flatten(&self, prefix: &str, out: &mut StateSink) {
        if let Some(v) = &self.velocity {
            out.push_tensor(prefix, VELOCITY, v.clone().into_data());
        }
    }

    fn state_unflatten(prefix: &str, src: &mut StateSource, device: &Device) -> Option<Self> {
        Some(SgdState {
            velocity: src
                .take_tensor(prefix, VELOCITY)
                .map(|data| Tensor::from_data(data, device)),
        })
    }
}

impl Optimizer for Sgd {
    type State<const D: usize> = SgdState<D>;

    fn step<const D: usize>(
        &self,
        lr: LearningRate,
        tensor: Tensor<D>,
        grad: Tensor<D>,
        state: Option<Self::State<D>>,
    ) -> (Tensor<D>, Option<Self::State<D>>) {
        let SgdSettings {
            momentum,
            dampening,
            weight_decay,
        } = self.settings;
        // Two passes (r2cnn_ops::scale_add: in place on flex, bit for bit the
        // composed arithmetic): the update `u` into the velocity's buffer (the gradient's
        // on the first step), then `p − lr·u` into the parameter's.
        let decay = (weight_decay != 0.0).then_some(weight_decay);
        let previous = state.and_then(|s| s.velocity);
        let update = match previous {
            Some(v) if momentum != 0.0 => {
                let kept = 1.0 - dampening;
                let decayed = decay.map(|d| (tensor.clone(), d * kept));
                scale_add(v, momentum, grad, kept, decayed)
            }
            _ => match decay {
                Some(d) => scale_add(grad, 1.0, tensor.clone(), d, None),
                None => grad,
            },
        };
        let tensor = scale_add(tensor, 1.0, update.clone(), -lr, None);
        let velocity = (momentum != 0.0).then_some(update);
        (tensor, Some(SgdState { velocity }))
    }

    fn to_device<const D: usize>(state: Self::State<D>, device: &Device) -> Self::State<D> {
        SgdState {
            velocity: state.velocity.map(|v| v.to_device(device)),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use burn::module::Param;
    use burn::nn::{Linear, LinearConfig};
    use burn::optim::decay::WeightDecayConfig;
    use burn::optim::momentum::MomentumConfig;
    use burn::optim::{GradientsParams, SgdConfig};
    use burn::tensor::TensorData;
    use burn::tensor::Tolerance;

    /// The update by hand in f64, PyTorch's formula (torch/optim/sgd.py, `_single_tensor_sgd`).
    fn reference(p: &mut [f64], v: &mut Option<Vec<f64>>, g: &[f64], lr: f64, s: SgdSettings) {
        let g: Vec<f64> = g
            .iter()
            .zip(p.iter())
            .map(|(g, p)| g + s.weight_decay * p)
            .collect();
        let buf = match v.take() {
            None => g,
            Some(b) => b
                .iter()
                .zip(&g)
                .map(|(b, g)| s.momentum * b + (1.0 - s.dampening) * g)
                .collect(),
        };
        for (p, b) in p.iter_mut().zip(&buf) {
            *p -= lr * b;
        }
        *v = Some(buf);
    }

    /// Deterministic values (no RNG: the device's seeded stream is shared by parallel tests).
    fn ramp(shape: [usize; 2], phase: f64, device: &Device) -> Tensor<2> {
        let v: Vec<f32> = (0..shape[0] * shape[1])
            .map(|i| ((i as f64 * 0.37 + phase).sin() * 0.8) as f32)
            .collect();
        Tensor::from_data(TensorData::new(v, shape), device)
    }

    fn linear(d_in: usize, d_out: usize, device: &Device) -> Linear {
        let mut l: Linear = LinearConfig::new(d_in, d_out).init(device);
        l.weight = Param::from_tensor(ramp([d_in, d_out], 0.1, device));
        l.bias = Some(Param::from_tensor(
            ramp([1, d_out], 2.0, device).reshape([d_out]),
        ));
        l
    }

    fn values(t: Tensor<2>) -> Vec<f64> {
        t.into_data()
            .try_to_vec::<f32>()
            .unwrap()
            .into_iter()
            .map(f64::from)
            .collect()
    }

    /// Three steps on a linear layer with a loss whose gradient changes from step to step:
    /// the weights before and after each step, and the weight gradient of each step.
    fn run(
        mut optim: ModuleOptimizer,
        lrs: &[f64],
        device: &Device,
    ) -> (Vec<Vec<f64>>, Vec<Vec<f64>>) {
        let mut layer = linear(5, 3, device);
        let start = values(layer.weight.val().inner());
        let x = ramp([4, 5], 0.7, device);
        let (mut weights, mut grads) = (vec![start], Vec::new());
        for &lr in lrs {
            let y = layer.forward(x.clone());
            let loss = (y.clone() * y).sum();
            let g = loss.backward();
            grads.push(values(layer.weight.val().grad(&g).unwrap()));
            let g = GradientsParams::from_grads(g, &layer);
            layer = optim.step(lr, layer, g);
            weights.push(values(layer.weight.val().inner()));
        }
        (weights, grads)
    }

    #[test]
    fn matches_pytorchs_formula_and_burns_sgd() {
        let device = Device::flex().autodiff();
        let lrs = [0.1, 0.05, 0.1];
        for s in [
            SgdSettings {
                momentum: 0.9,
                dampening: 0.0,
                weight_decay: 0.0005,
            },
            SgdSettings {
                momentum: 0.8,
                dampening: 0.3,
                weight_decay: 0.01,
            },
            SgdSettings {
                momentum: 0.0,
                dampening: 0.0,
                weight_decay: 0.0,
            },
        ] {
            let (ours, grads) = run(s.init(), &lrs, &device);
            // The formula, fed the gradients our run saw, from the same start.
            let mut p = ours[0].clone();
            let mut v = None;
            for (k, (&lr, g)) in lrs.iter().zip(&grads).enumerate() {
                reference(&mut p, &mut v, g, lr, s);
                for (a, e) in ours[k + 1].iter().zip(&p) {
                    assert!(
                        (a - e).abs() < 1e-5 * (1.0 + e.abs()),
                        "{s:?} step {k}: {a} vs {e}"
                    );
                }
            }
            // Burn's SGD with the same settings takes the same path.
            let burn_sgd = SgdConfig::new()
                .with_momentum((s.momentum != 0.0).then_some(MomentumConfig {
                    momentum: s.momentum,
                    dampening: s.dampening,
                    nesterov: false,
                }))
                .with_weight_decay((s.weight_decay != 0.0).then_some(WeightDecayConfig {
                    penalty: s.weight_decay as f32,
                }))
                .init();
            let (theirs, _) = run(burn_sgd, &lrs, &device);
            for (a, b) in ours.iter().zip(&theirs) {
                for (a, b) in a.iter().zip(b) {
                    assert!((a - b).abs() < 1e-6 * (1.0 + b.abs()), "{s:?}: {a} vs {b}");
                }
            }
        }
    }

    #[test]
    fn state_round_trips_and_reads_burns_sgd_state() {
        let device = Device::flex().autodiff();
        let s = SgdSettings {
            momentum: 0.9,
            dampening: 0.0,
            weight_decay: 0.0005,
        };
        // Burn's SGD writes a state after one step; ours must continue from it exactly as
        // Burn's own would.
        let layer = linear(4, 2, &device);
        let x = ramp([3, 4], 1.3, &device);
        let grads_of = |l: &Linear| {
            let y = l.forward(x.clone());
            GradientsParams::from_grads((y.clone() * y).sum().backward(), l)
        };
        let mut burn_sgd = SgdConfig::new()
            .with_momentum(Some(MomentumConfig {
                momentum: 0.9,
                dampening: 0.0,
                nesterov: false,
            }))
            .with_weight_decay(Some(WeightDecayConfig { penalty: 0.0005 }))
            .init();
        let g = grads_of(&layer);
        let layer = burn_sgd.step(0.1, layer, g);
        let bytes = burn_sgd.into_bytes().expect("burn state");
        let mut ours = s
            .init()
            .from_bytes(bytes)
            .expect("our optimiser reads Burn's state");
        let g = grads_of(&layer);
        let a = ours.step(0.1, layer.clone(), g);
        let g = grads_of(&layer);
        let b = burn_sgd.step(0.1, layer, g);
        let w = |l: &Linear| l.weight.val().inner();
        w(&a)
            .into_data()
            .assert_approx_eq::<f32>(&w(&b).into_data(), Tolerance::rel_abs(1e-6, 1e-7));
        // And our state written, read back, continues identically.
        let bytes = ours.into_bytes().expect("our state");
        let mut again = s.init().from_bytes(bytes).expect("round trip");
        let g1 = grads_of(&a);
        let g2 = grads_of(&a);
        let c = ours.step(0.1, a.clone(), g1);
        let d = again.step(0.1, a, g2);
        assert_eq!(w(&c).into_data(), w(&d).into_data());
    }
}
