use burn::module::Param;
use burn::nn::conv::Conv2d;

use burn::prelude::*;
use r2cnn_ops::Then;

/// Which normalisation a backbone layer applies ([`Norm::kind`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NormKind {
    /// torchvision's `FrozenBatchNorm2d`: batch normalisation with fixed statistics and affine
    /// parameters (detection models train with 1–2 images per batch, far too few for batch
    /// statistics), `y = (x − running_mean) / sqrt(running_var + eps) · weight + bias` per
    /// channel; none of the four tensors receives a gradient. For pretrained ImageNet weights.
    FrozenBatch,
    /// Group normalisation (Wu & He 2018) with this many groups: statistics per image over
    /// groups of channels, trainable `weight` and `bias`, the running statistics unused. For
    /// training from random weights, where identity "frozen" statistics normalise nothing.
    Group(usize),
}

/// The normalisation after each backbone convolution: frozen batch norm or trained group
/// norm, as [`Norm::kind`] says. Field names are torchvision's `FrozenBatchNorm2d`'s, so
/// checkpoints load without renaming; both kinds hold the same four tensors.
#[derive(Module, Debug)]
pub struct Norm {
    /// Per-channel scale γ.
    pub weight: Param<Tensor<1>>,
    /// Per-channel shift β.
    pub bias: Param<Tensor<1>>,
    /// Running mean from ImageNet training.
    pub running_mean: Param<Tensor<1>>,
    /// Running variance from ImageNet training.
    pub running_var: Param<Tensor<1>>,
    /// Added to the variance (torchvision: 1e-5).
    pub epsilon: f64,
    /// Frozen batch norm or group norm.
    #[module(skip)]
    pub kind: NormKind,
}

impl Norm {
    /// An identity-initialised frozen batch norm over `channels` channels (weight 1, bias 0,
    /// mean 0, variance 1), to be overwritten by a checkpoint.
    pub fn frozen_batch(channels: usize, device: &Device) -> Self {
        let frozen = |t: Tensor<1>| Param::from_tensor(t).set_require_grad(false);
        Norm {
            weight: frozen(Tensor::ones([channels], device)),
            bias: frozen(Tensor::zeros([channels], device)),
            running_mean: frozen(Tensor::zeros([channels], device)),
            running_var: frozen(Tensor::ones([channels], device)),
            epsilon: 1e-5,
            kind: NormKind::FrozenBatch,
        }
    }

    /// A group normalisation over `channels` in `groups` groups (clamped to a divisor of
    /// `channels`), weight 1 and bias 0, both trainable.
    pub fn group(channels: usize, groups: usize, device: &Device) -> Self {
        let mut g = groups.clamp(1, channels);
        while !channels.is_multiple_of(g) {
            g -= 1;
        }
        let mut layer = Self::frozen_batch(channels, device);
        layer.weight = Param::from_tensor(Tensor::ones([channels], device));
        layer.bias = Param::from_tensor(Tensor::zeros([channels], device));
        layer.kind = NormKind::Group(g);
        layer
    }

    /// The per-channel `(scale, shift)` this layer applies: `y = x·scale + shift`.
    pub fn scale_shift(&self) -> (Tensor<1>, Tensor<1>) {
        let scale =
            self.weight.val().detach() / (self.running_var.val().detach() + self.epsilon).sqrt();
        let shift = self.bias.val().detach() - self.running_mean.val().detach() * scale.clone();
        (scale, shift)
    }

    /// `self.forward(conv.forward(x))`, with a frozen batch norm folded into the
    /// convolution: `conv(x; w)·scale + (b·scale + shift)`, through
    /// [`r2cnn_ops::conv_layer::forward_then`] — outside autodiff graphs on flex the scale is applied in
    /// the convolution's output pass; in a tracked graph it multiplies the (small) weights, one
    /// product instead of a product and a sum over the (large) output, in the forward and again
    /// in the backward pass, the weights still getting their gradient through it. Group norm
    /// (statistics of the output) falls back to the two steps.
    ///
    /// # Shapes
    /// `[N, Cin, H, W] → [N, C, H', W']`
    pub fn forward_after(&self, conv: &Conv2d, x: Tensor<4>) -> Tensor<4> {
        self.forward_after_then(conv, x, Then::Nothing)
    }

    /// `then` applied to [`Norm::forward_after`]: through
    /// [`r2cnn_ops::conv_layer::forward_then`], which fuses the ReLU and the residual sum into the
    /// convolution outside autodiff graphs on flex.
    pub fn forward_after_then(
        &self,
        conv: &Conv2d,
        x: Tensor<4>,
        then: Then<Tensor<4>>,
    ) -> Tensor<4> {
        if let NormKind::Group(_) = self.kind {
            return then.apply(self.forward(r2cnn_ops::conv_layer::forward(conv, x)));
        }
        let (scale, shift) = self.scale_shift();
        let weight = conv.weight.val();
        let bias = match &conv.bias {
            Some(b) => b.val() * scale.clone() + shift,
            None => shift,
        };
        r2cnn_ops::conv_layer::forward_then(conv, x, weight, Some(scale), Some(bias), then)
    }

    /// # Shapes
    /// `[N, C, H, W] → [N, C, H, W]`
    pub fn forward(&self, x: Tensor<4>) -> Tensor<4> {
        if let NormKind::Group(g) = self.kind {
            let [n, c, h, w] = x.dims();
            let x = x.reshape([n, g, (c / g) * h * w]);
            let mean = x.clone().mean_dim(2);
            let centred = x - mean;
            let var = centred.clone().powi_scalar(2).mean_dim(2);
            let y = (centred / (var + self.epsilon).sqrt()).reshape([n, c, h, w]);
            return y * self.weight.val().reshape([1, c, 1, 1])
                + self.bias.val().reshape([1, c, 1, 1]);
        }
        let (scale, shift) = self.scale_shift();
        let c = scale.dims()[0];
        x * scale.reshape([1, c, 1, 1]) + shift.reshape([1, c, 1, 1])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn folding_into_the_convolution_changes_nothing() {
        // A strided, padded 3x3 convolution and a strided 1x1 (with a bias) followed by
        // frozen BN with non-trivial statistics: folded and two-step give the same output
        // and the same weight gradient.
        use burn::nn::PaddingConfig2d;
        use burn::nn::conv::Conv2dConfig;
        let device = Device::flex().autodiff();
        let mut rng = grasp_geom::rng::SplitMix64::new(4);
        let mut random = |n: usize, lo: f64, hi: f64| -> Vec<f32> {
            (0..n).map(|_| rng.uniform(lo, hi) as f32).collect()
        };
        // 3x3 goes through Burn's conv2d, 1x1 through r2cnn_ops::conv_layer's columns.
        for k in [3, 1] {
            let p = k / 2;
            let conv = Conv2dConfig::new([3, 4], [k, k])
                .with_stride([2, 2])
                .with_padding(PaddingConfig2d::Explicit(p, p, p, p))
                .init(&device);
            let mut bn = Norm::frozen_batch(4, &device);
            let t1 = |v: Vec<f32>| {
                Param::from_tensor(Tensor::from_data(TensorData::new(v, [4]), &device))
            };
            bn.weight = t1(random(4, 0.5, 2.0)).set_require_grad(false);
            bn.bias = t1(random(4, -1.0, 1.0)).set_require_grad(false);
            bn.running_mean = t1(random(4, -1.0, 1.0)).set_require_grad(false);
            bn.running_var = t1(random(4, 0.2, 3.0)).set_require_grad(false);
            let x = Tensor::<4>::from_data(
                TensorData::new(random(2 * 3 * 9 * 7, -1.0, 1.0), [2, 3, 9, 7]),
                &device,
            );
            let run = |folded: bool| {
                let y = if folded {
                    bn.forward_after(&conv, x.clone())
                } else {
                    bn.forward(conv.forward(x.clone()))
                };
                let grads = (y.clone() * y.clone()).sum().backward();
                let g = conv.weight.val().grad(&grads).unwrap();
                let v = |t: Tensor<4>| t.into_data().try_to_vec::<f32>().unwrap();
                (y.dims(), v(y), v(g))
            };
            let (dims, y, g) = run(true);
            let (want_dims, want_y, want_g) = run(false);
            assert_eq!(dims, want_dims);
            for (a, b) in y.iter().zip(&want_y).chain(g.iter().zip(&want_g)) {
                assert!((a - b).abs() < 1e-4 * (1.0 + b.abs()), "{a} vs {b}");
            }
        }
    }

    #[test]
    fn group_norm_normalises_each_group_of_each_image() {
        let device = Device::flex();
        // 2 images, 4 channels, 2 groups; values chosen so every group has a different
        // mean and spread.
        let v: Vec<f32> = (0..2 * 4 * 3)
            .map(|i| (i * i % 7) as f32 + i as f32)
            .collect();
        let x = Tensor::<4>::from_data(TensorData::new(v, [2, 4, 3, 1]), &device);
        let gn = Norm::group(4, 2, &device);
        assert_eq!(gn.kind, NormKind::Group(2));
        let y = gn.forward(x).reshape([2, 2, 6]);
        let mean = y
            .clone()
            .mean_dim(2)
            .into_data()
            .try_to_vec::<f32>()
            .unwrap();
        let var = y
            .powi_scalar(2)
            .mean_dim(2)
            .into_data()
            .try_to_vec::<f32>()
            .unwrap();
        for (m, v) in mean.iter().zip(&var) {
            assert!(m.abs() < 1e-5 && (v - 1.0).abs() < 1e-3, "mean {m} var {v}");
        }
        // Groups clamp to a divisor of the channel count.
        assert_eq!(Norm::group(6, 4, &device).kind, NormKind::Group(3));
    }
}
