//! ResNet in torchvision's exact layout (`torchvision.models.resnet`), cut after `layer3`: the
//! stride-16 "C4" feature map that Faster R-CNN C4 (and R2CNN) put the RPN on.
//!
//! Module and field names follow torchvision's state-dict keys (`conv1`, `bn1`,
//! `layer1.0.conv2`, …) so ImageNet checkpoints load by path; only `downsample.0`/`.1`
//! become `downsample.conv`/`.bn` (see [`weights`]).

mod norm;
pub mod weights;

use burn::nn::PaddingConfig2d;
use burn::nn::conv::{Conv2d, Conv2dConfig};
use burn::prelude::*;
use r2cnn_ops::Then;

pub use norm::{Norm, NormKind};

/// Which ResNet. In a config it is torchvision's name (`"resnet50"`, see
/// [`ResNetDepth::torchvision_name`]).
#[derive(Clone, Debug, Copy, PartialEq, Eq)]
pub enum ResNetDepth {
    /// ResNet-18: basic blocks [2, 2, 2, 2]; C4 has 256 channels.
    R18,
    /// ResNet-34: basic blocks [3, 4, 6, 3]; C4 has 256 channels.
    R34,
    /// ResNet-50: bottlenecks [3, 4, 6, 3]; C4 has 1024 channels (the paper's).
    R50,
    /// ResNet-101: bottlenecks [3, 4, 23, 3]; C4 has 1024 channels.
    R101,
}

impl ResNetDepth {
    /// Blocks in layer1..layer3 (layer4 is not part of C4).
    pub fn blocks(self) -> [usize; 3] {
        match self {
            ResNetDepth::R18 => [2, 2, 2],
            ResNetDepth::R34 | ResNetDepth::R50 => [3, 4, 6],
            ResNetDepth::R101 => [3, 4, 23],
        }
    }

    /// Whether the blocks are bottlenecks (expansion 4) rather than basic blocks.
    pub fn bottleneck(self) -> bool {
        matches!(self, ResNetDepth::R50 | ResNetDepth::R101)
    }

    /// Channels of the C4 output.
    pub fn c4_channels(self) -> usize {
        if self.bottleneck() { 1024 } else { 256 }
    }

    /// Every variant, in order of depth.
    pub const ALL: [ResNetDepth; 4] = [
        ResNetDepth::R18,
        ResNetDepth::R34,
        ResNetDepth::R50,
        ResNetDepth::R101,
    ];

    /// The variant of a torchvision name (`resnet18`, `resnet34`, `resnet50`, `resnet101`):
    /// the names a config accepts.
    pub fn from_torchvision_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|d| d.torchvision_name() == name)
    }

    /// torchvision's name, e.g. `resnet50`.
    pub fn torchvision_name(self) -> &'static str {
        match self {
            ResNetDepth::R18 => "resnet18",
            ResNetDepth::R34 => "resnet34",
            ResNetDepth::R50 => "resnet50",
            ResNetDepth::R101 => "resnet101",
        }
    }
}

impl std::fmt::Display for ResNetDepth {
    /// torchvision's name, as configs spell it.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.torchvision_name())
    }
}

impl burn::serde::Serialize for ResNetDepth {
    fn serialize<S: burn::serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(self.torchvision_name())
    }
}

impl<'de> burn::serde::Deserialize<'de> for ResNetDepth {
    fn deserialize<D: burn::serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let name = <String as burn::serde::Deserialize>::deserialize(d)?;
        Self::from_torchvision_name(&name).ok_or_else(|| {
            let names: Vec<&str> = Self::ALL.iter().map(|d| d.torchvision_name()).collect();
            burn::serde::de::Error::custom(format!(
                "unknown backbone `{name}`: expected one of {}",
                names.join(", ")
            ))
        })
    }
}

/// Backbone settings.
#[derive(Config, Debug, PartialEq)]
pub struct ResNetC4Config {
    /// The ResNet variant.
    #[config(default = "ResNetDepth::R50")]
    pub depth: ResNetDepth,
    /// How many of the C4 stages train, counted from the top, as torchvision's
    /// `trainable_backbone_layers` restricted to C4: 0 = none, 1 = layer3, 2 = layer2–3,
    /// 3 = layer1–3, 4 = everything including the stem. Default 2: stem and layer1 frozen.
    #[config(default = 2)]
    pub trainable_layers: usize,
    /// 0: frozen batch norm everywhere (torchvision; for ImageNet weights). N > 0: group norm
    /// with N groups, trained, for training from random weights.
    #[config(default = 0)]
    pub norm_groups: usize,
    /// Channels of the input: 3 for colour (the paper's), 4 for RGB-D, 1 for depth alone.
    /// ImageNet weights fit any of them ([`weights::load_torchvision`] adapts conv1). A run's
    /// config derives it from `data.input`.
    #[config(default = 3)]
    pub in_channels: usize,
}

fn norm(channels: usize, groups: usize, device: &Device) -> Norm {
    if groups == 0 {
        Norm::frozen_batch(channels, device)
    } else {
        Norm::group(channels, groups, device)
    }
}

/// A 1x1 convolution + frozen BN on the shortcut where the shape changes.
#[derive(Module, Debug)]
pub struct Downsample {
    /// torchvision `downsample.0`.
    pub conv: Conv2d,
    /// torchvision `downsample.1`.
    pub bn: Norm,
}

impl Downsample {
    fn forward(&self, x: Tensor<4>) -> Tensor<4> {
        self.bn.forward_after(&self.conv, x)
    }
}

/// One residual block: torchvision's `BasicBlock` (conv3 absent) or `Bottleneck` (stride on
/// the 3x3 convolution, "ResNet v1.5").
#[derive(Module, Debug)]
pub struct Block {
    /// 3x3 (basic) or 1x1 (bottleneck).
    pub conv1: Conv2d,
    /// BN after conv1.
    pub bn1: Norm,
    /// 3x3, carries the stride.
    pub conv2: Conv2d,
    /// BN after conv2.
    pub bn2: Norm,
    /// 1x1 expansion (bottleneck only).
    pub conv3: Option<Conv2d>,
    /// BN after conv3 (bottleneck only).
    pub bn3: Option<Norm>,
    /// Shortcut projection where the shape changes.
    pub downsample: Option<Downsample>,
}

fn conv(cin: usize, cout: usize, k: usize, stride: usize, device: &Device) -> Conv2d {
    Conv2dConfig::new([cin, cout], [k, k])
        .with_stride([stride, stride])
        .with_padding(PaddingConfig2d::Explicit(k / 2, k / 2, k / 2, k / 2))
        .with_bias(false)
        .init(device)
}

impl Block {
    fn new(
        bottleneck: bool,
        cin: usize,
        planes: usize,
        stride: usize,
        groups: usize,
        device: &Device,
    ) -> Self {
        let cout = if bottleneck { planes * 4 } else { planes };
        let downsample = (stride != 1 || cin != cout).then(|| Downsample {
            conv: conv(cin, cout, 1, stride, device),
            bn: norm(cout, groups, device),
        });
        if bottleneck {
            Block {
                conv1: conv(cin, planes, 1, 1, device),
                bn1: norm(planes, groups, device),
                conv2: conv(planes, planes, 3, stride, device),
                bn2: norm(planes, groups, device),
                conv3: Some(conv(planes, cout, 1, 1, device)),
                bn3: Some(norm(cout, groups, device)),
                downsample,
            }
        } else {
            Block {
                conv1: conv(cin, planes, 3, stride, device),
                bn1: norm(planes, groups, device),
                conv2: conv(planes, planes, 3, 1, device),
                bn2: norm(planes, groups, device),
                conv3: None,
                bn3: None,
                downsample,
            }
        }
    }

    /// # Shapes
    /// `[N, Cin, H, W] → [N, Cout, H / stride, W / stride]`
    pub fn forward(&self, x: Tensor<4>) -> Tensor<4> {
        let identity = match &self.downsample {
            Some(d) => d.forward(x.clone()),
            None => x.clone(),
        };
        let y = self.bn1.forward_after_then(&self.conv1, x, Then::Relu);
        match (&self.conv3, &self.bn3) {
            (Some(c3), Some(b3)) => {
                let y = self.bn2.forward_after_then(&self.conv2, y, Then::Relu);
                b3.forward_after_then(c3, y, Then::AddRelu(identity))
            }
            _ => self
                .bn2
                .forward_after_then(&self.conv2, y, Then::AddRelu(identity)),
        }
    }
}

/// ResNet stem + layer1..layer3 with frozen batch norm: the C4 feature extractor.
#[derive(Module, Debug)]
pub struct ResNetC4 {
    /// 7x7/2 stem convolution.
    pub conv1: Conv2d,
    /// Stem BN.
    pub bn1: Norm,
    /// Stride 4, 64·e channels.
    pub layer1: Vec<Block>,
    /// Stride 8, 128·e channels.
    pub layer2: Vec<Block>,
    /// Stride 16, 256·e channels.
    pub layer3: Vec<Block>,
    /// Which stages were frozen (0 = stem, 1..3 = layers), for the gradient policy.
    pub trainable_layers: usize,
}

impl ResNetC4Config {
    /// Builds the backbone with random convolution weights and identity batch norm (load a
    /// checkpoint with [`weights::load_torchvision`]), then freezes the configured stages.
    pub fn init(&self, device: &Device) -> ResNetC4 {
        assert!(
            self.trainable_layers <= 4,
            "trainable_layers is 0..=4, got {}",
            self.trainable_layers
        );
        let bottleneck = self.depth.bottleneck();
        let e = if bottleneck { 4 } else { 1 };
        let mut cin = 64;
        let mut layer = |planes: usize, n: usize, stride: usize| -> Vec<Block> {
            (0..n)
                .map(|i| {
                    let b = Block::new(
                        bottleneck,
                        cin,
                        planes,
                        if i == 0 { stride } else { 1 },
                        self.norm_groups,
                        device,
                    );
                    cin = planes * e;
                    b
                })
                .collect()
        };
        let [n1, n2, n3] = self.depth.blocks();
        let layer1 = layer(64, n1, 1);
        let layer2 = layer(128, n2, 2);
        let layer3 = layer(256, n3, 2);
        ResNetC4 {
            conv1: conv(self.in_channels, 64, 7, 2, device),
            bn1: norm(64, self.norm_groups, device),
            layer1,
            layer2,
            layer3,
            trainable_layers: self.trainable_layers,
        }
        .apply_freezing()
    }
}

impl ResNetC4 {
    /// Turns gradients off for the frozen stages (batch norm is frozen everywhere regardless;
    /// group norm trains with its stage).
    /// Call again after loading weights: loading replaces parameters.
    pub fn apply_freezing(mut self) -> Self {
        let t = self.trainable_layers;
        // Stage k (0 = stem, 1..=3 = layerk) trains iff k > 3 - t... i.e. the top t stages.
        let trains = |stage: usize| stage + t >= 4;
        if !trains(0) {
            self.conv1 = self.conv1.no_grad();
        }
        let freeze = |blocks: Vec<Block>, stage: usize| -> Vec<Block> {
            if trains(stage) {
                blocks
            } else {
                blocks.into_iter().map(Module::no_grad).collect()
            }
        };
        self.layer1 = freeze(self.layer1, 1);
        self.layer2 = freeze(self.layer2, 2);
        self.layer3 = freeze(self.layer3, 3);
        self
    }

    /// A short description for messages, e.g. `resnet50 C4`.
    pub fn describe(&self) -> String {
        let bottleneck = self.layer1.first().is_some_and(|b| b.conv3.is_some());
        let n = self.layer1.len() + self.layer2.len() + self.layer3.len();
        let name = match (bottleneck, n) {
            (false, 6) => "resnet18",
            (false, 13) => "resnet34",
            (true, 13) => "resnet50",
            (true, 30) => "resnet101",
            _ => "resnet",
        };
        format!("{name} C4")
    }

    /// # Shapes
    /// `[N, in_channels, H, W]` (ImageNet-normalised RGB, then depth) `→ [N, C4, ⌈H/16⌉, ⌈W/16⌉]`
    pub fn forward(&self, x: Tensor<4>) -> Tensor<4> {
        let x = self.bn1.forward_after_then(&self.conv1, x, Then::Relu);
        let mut x = r2cnn_ops::max_pool2d(x, [3, 3], [2, 2], [1, 1]);
        for b in self.layer1.iter().chain(&self.layer2).chain(&self.layer3) {
            x = b.forward(x);
        }
        x
    }
}
