//! A detector's network input: the colour image and, for depth inputs, the prepared depth
//! image ([`cornell_data::depth`]), as the `[N, C, H, W]` tensor of the run's
//! [`InputKind`]. Colour channels are ImageNet-normalised as torchvision does
//! ([`r2cnn_model::input`]); the depth channel is the standardised depth `z`.
//!
//! | `data.input` | channels |
//! |---|---|
//! | `rgb` | R, G, B |
//! | `rgd` | R, G, and blue ← depth (`z ∈ [−3, 3]` → [0, 1], then blue's ImageNet normalisation) |
//! | `rgbd` | R, G, B, z |
//! | `depth` | z |

use burn::prelude::*;
use burn::tensor::TensorData;
use cornell_data::DepthImage;
use cornell_data::depth::{InputKind, rgd_blue};
use image::RgbImage;
use r2cnn_model::input::{IMAGENET_MEAN, IMAGENET_STD};

/// One image of a batch: the colour image and its prepared depth (required unless `rgb`).
#[derive(Debug, Clone, Copy)]
pub struct InputImage<'a> {
    /// Colour, `W x H`.
    pub rgb: &'a RgbImage,
    /// Prepared depth of the same size (`z`), for depth inputs.
    pub depth: Option<&'a DepthImage>,
}

/// The batch tensor `[N, kind.channels(), H, W]`.
///
/// # Panics
/// If the list is empty, the images differ in size, a depth image's size is not its colour
/// image's, or a depth input lacks its depth image: caller bugs (the data pipeline and
/// [`crate::Detector`] check what users give them first).
pub fn input_tensor(kind: InputKind, images: &[InputImage<'_>], device: &Device) -> Tensor<4> {
    let (w, h) = images.first().expect("at least one image").rgb.dimensions();
    let (w, h) = (w as usize, h as usize);
    let c = kind.channels();
    let mut data = Vec::with_capacity(images.len() * c * h * w);
    let colour = |data: &mut Vec<f32>, raw: &[u8], ch: usize| {
        let (m, s) = (IMAGENET_MEAN[ch], IMAGENET_STD[ch]);
        data.extend(
            raw[ch..]
                .iter()
                .step_by(3)
                .map(|&v| (f32::from(v) / 255.0 - m) / s),
        );
    };
    for img in images {
        assert_eq!(
            img.rgb.dimensions(),
            (w as u32, h as u32),
            "a batch holds images of one size"
        );
        let raw = img.rgb.as_raw();
        let depth = || {
            let d = img.depth.expect("a depth input has its depth image");
            assert_eq!(
                (d.width as usize, d.height as usize),
                (w, h),
                "depth and colour of one size"
            );
            &d.data
        };
        match kind {
            InputKind::Rgb => (0..3).for_each(|ch| colour(&mut data, raw, ch)),
            InputKind::Rgd => {
                colour(&mut data, raw, 0);
                colour(&mut data, raw, 1);
                let (m, s) = (IMAGENET_MEAN[2], IMAGENET_STD[2]);
                data.extend(depth().iter().map(|&z| (rgd_blue(z) - m) / s));
            }
            InputKind::Rgbd => {
                (0..3).for_each(|ch| colour(&mut data, raw, ch));
                data.extend_from_slice(depth());
            }
            InputKind::Depth => data.extend_from_slice(depth()),
        }
    }
    Tensor::from_data(TensorData::new(data, [images.len(), c, h, w]), device)
}

/// The depth image a dataset keeps beside a colour image: Cornell's `pcdNNNNd.tiff` for
/// `pcdNNNNr.png`, Jacquard's `N_ID_perfect_depth.tiff` for `N_ID_RGB.png` (a network that
/// reads depth needs it for every image).
pub fn depth_beside(image: &std::path::Path) -> anyhow::Result<std::path::PathBuf> {
    match cornell_data::depth_path_beside(image) {
        Some(depth) => Ok(depth),
        None => anyhow::bail!(
            "{}: this network reads depth, found beside a dataset's colour image as {}; give the \
             depth with --depth (one image)",
            image.display(),
            cornell_data::format::depth_namings()
        ),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use image::Rgb;

    /// Channel layout of every kind, against the formulas of the module docs.
    #[test]
    fn channels_of_every_kind() {
        let rgb = RgbImage::from_pixel(3, 2, Rgb([255, 0, 51]));
        let depth = DepthImage {
            width: 3,
            height: 2,
            data: vec![-3.0, -1.5, 0.0, 1.5, 3.0, 4.0],
        };
        let img = InputImage {
            rgb: &rgb,
            depth: Some(&depth),
        };
        let device = Device::flex();
        let values = |kind| -> Vec<f32> {
            let t = input_tensor(kind, &[img, img], &device);
            assert_eq!(t.dims(), [2, kind.channels(), 2, 3]);
            t.into_data().try_to_vec().unwrap()
        };
        let red = (1.0 - 0.485) / 0.229;
        let blue = (0.2 - 0.406) / 0.225;
        let close = |a: f32, b: f32| (a - b).abs() < 1e-5;
        let rgb_v = values(InputKind::Rgb);
        assert!(close(rgb_v[0], red) && close(rgb_v[12], blue) && close(rgb_v[18], red));
        let rgbd = values(InputKind::Rgbd);
        assert_eq!(&rgbd[..18], &rgb_v[..18]);
        assert_eq!(&rgbd[18..24], &depth.data[..]);
        let d = values(InputKind::Depth);
        assert_eq!(&d[..6], &depth.data[..]);
        assert_eq!(&d[6..12], &depth.data[..]);
        let rgd = values(InputKind::Rgd);
        assert_eq!(&rgd[..12], &rgb_v[..12]);
        // z = −3 → blue 0, z = 0 → 0.5, z = 3 and beyond → 1.
        let b = |v: f32| (v - 0.406) / 0.225;
        assert!(close(rgd[12], b(0.0)) && close(rgd[14], b(0.5)) && close(rgd[13], b(0.25)));
        assert!(close(rgd[16], b(1.0)) && close(rgd[17], b(1.0)));
    }
}
