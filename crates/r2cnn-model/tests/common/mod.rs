//! Helpers shared by the model's integration tests.

use burn::prelude::*;
use burn::tensor::TensorData;
use grasp_geom::GraspRect;
use r2cnn_model::roi_heads::RoiHeadsConfig;
use r2cnn_model::{R2cnnConfig, ResNetC4Config, ResNetDepth};

/// ResNet-18 with a narrow RoI head: fast enough for gradient and golden tests.
pub fn small_config() -> R2cnnConfig {
    R2cnnConfig::new()
        .with_backbone(ResNetC4Config::new().with_depth(ResNetDepth::R18))
        .with_roi_heads(
            RoiHeadsConfig::new()
                .with_reduce_channels(32)
                .with_hidden(64),
        )
}

/// Two ground-truth grasps inside a 128x128 image.
pub fn grasps() -> Vec<GraspRect> {
    vec![
        GraspRect::from_degrees(60.0, 64.0, 50.0, 20.0, 30.0).unwrap(),
        GraspRect::from_degrees(80.0, 70.0, 40.0, 16.0, -60.0).unwrap(),
    ]
}

/// A deterministic 1x3x128x128 input: a smooth pattern, no RNG involved.
pub fn pattern_input(device: &Device) -> Tensor<4> {
    let mut v = Vec::with_capacity(3 * 128 * 128);
    for c in 0..3 {
        for y in 0..128 {
            for x in 0..128 {
                v.push(((x as f32 * 0.11 + c as f32).sin() * (y as f32 * 0.07).cos()) * 1.5);
            }
        }
    }
    Tensor::from_data(TensorData::new(v, [1, 3, 128, 128]), device)
}
