//! Images to network input: RGB8 → float, ImageNet normalisation (torchvision's
//! `mean = (0.485, 0.456, 0.406)`, `std = (0.229, 0.224, 0.225)` on values in [0, 1]).

use burn::prelude::*;
use burn::tensor::TensorData;
use image::RgbImage;

/// torchvision's ImageNet channel means.
pub const IMAGENET_MEAN: [f32; 3] = [0.485, 0.456, 0.406];
/// torchvision's ImageNet channel standard deviations.
pub const IMAGENET_STD: [f32; 3] = [0.229, 0.224, 0.225];

/// Converts equally sized RGB images into one normalised batch.
///
/// # Shapes
/// `N` images of `W x H` → `[N, 3, H, W]`
///
/// # Panics
/// If the images differ in size or the list is empty (a caller bug).
pub fn images_to_tensor(images: &[&RgbImage], device: &Device) -> Tensor<4> {
    let (w, h) = images.first().expect("at least one image").dimensions();
    let (w, h) = (w as usize, h as usize);
    let mut data = Vec::with_capacity(images.len() * 3 * h * w);
    for img in images {
        assert_eq!(
            img.dimensions(),
            (w as u32, h as u32),
            "a batch holds images of one size"
        );
        let raw = img.as_raw();
        for c in 0..3 {
            let (m, s) = (IMAGENET_MEAN[c], IMAGENET_STD[c]);
            data.extend(
                raw[c..]
                    .iter()
                    .step_by(3)
                    .map(|&v| (f32::from(v) / 255.0 - m) / s),
            );
        }
    }
    Tensor::from_data(TensorData::new(data, [images.len(), 3, h, w]), device)
}

#[cfg(test)]
mod tests {
    use super::*;
    use image::Rgb;

    #[test]
    fn layout_and_normalisation() {
        let mut img = RgbImage::from_pixel(4, 2, Rgb([255, 0, 128]));
        img.put_pixel(3, 1, Rgb([0, 255, 0]));
        let t = images_to_tensor(&[&img], &Device::flex());
        assert_eq!(t.dims(), [1, 3, 2, 4]);
        let v: Vec<f32> = t.into_data().try_to_vec().unwrap();
        // Channel 0 at (0, 0): (1 − 0.485) / 0.229; channel 1 at (x 3, y 1): (1 − 0.456) / 0.224.
        assert!((v[0] - (1.0 - 0.485) / 0.229).abs() < 1e-5);
        assert!((v[8 + 7] - (1.0 - 0.456) / 0.224).abs() < 1e-5);
    }
}
