use burn::module::Param;
use burn::prelude::*;

/// Batch normalisation with fixed statistics and affine parameters, as torchvision's
/// `FrozenBatchNorm2d` (detection models train with 1–2 images per batch, far too few for
/// batch statistics).
///
/// `y = (x − running_mean) / sqrt(running_var + eps) · weight + bias`, per channel. Field
/// names are torchvision's, so checkpoints load without renaming. None of the four tensors
/// receives a gradient.
#[derive(Module, Debug)]
pub struct FrozenBatchNorm2d {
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
}

impl FrozenBatchNorm2d {
    /// An identity-initialised layer over `channels` channels (weight 1, bias 0, mean 0,
    /// variance 1), to be overwritten by a checkpoint.
    pub fn new(channels: usize, device: &Device) -> Self {
        let frozen = |t: Tensor<1>| Param::from_tensor(t).set_require_grad(false);
        FrozenBatchNorm2d {
            weight: frozen(Tensor::ones([channels], device)),
            bias: frozen(Tensor::zeros([channels], device)),
            running_mean: frozen(Tensor::zeros([channels], device)),
            running_var: frozen(Tensor::ones([channels], device)),
            epsilon: 1e-5,
        }
    }

    /// The per-channel `(scale, shift)` this layer applies: `y = x·scale + shift`.
    pub fn scale_shift(&self) -> (Tensor<1>, Tensor<1>) {
        let scale =
            self.weight.val().detach() / (self.running_var.val().detach() + self.epsilon).sqrt();
        let shift = self.bias.val().detach() - self.running_mean.val().detach() * scale.clone();
        (scale, shift)
    }

    /// # Shapes
    /// `[N, C, H, W] → [N, C, H, W]`
    pub fn forward(&self, x: Tensor<4>) -> Tensor<4> {
        let (scale, shift) = self.scale_shift();
        let c = scale.dims()[0];
        x * scale.reshape([1, c, 1, 1]) + shift.reshape([1, c, 1, 1])
    }
}
