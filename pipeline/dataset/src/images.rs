//! Camera messages to the dataset's one pixel format: decode `sensor_msgs` Image (rgb8,
//! bgr8, mono8) or CompressedImage (png, jpeg), check sizes, then an optional centre crop
//! and resize (the paper crops 180×180 and resizes to 256×256).

use image::{RgbImage, imageops};
use serde::{Deserialize, Serialize};
use unbolt_schemas::{CompressedImageMsg, ImageMsg};

/// What to do to every image after decoding.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ImagePrep {
    /// Crop a centred square of this many pixels first. Default none.
    pub crop_px: Option<u32>,
    /// Then resize to this square size (triangle filter). Default none.
    pub resize_px: Option<u32>,
}

/// Decodes an uncompressed image, checking that its buffer matches its header.
pub fn decode_raw(msg: &ImageMsg) -> Result<RgbImage, String> {
    let (w, h) = (msg.width, msg.height);
    if w == 0 || h == 0 {
        return Err(format!("image is {w}x{h}"));
    }
    let channels: u32 = match msg.encoding.as_str() {
        "rgb8" | "bgr8" => 3,
        "mono8" => 1,
        other => {
            return Err(format!(
                "image encoding `{other}` is not supported (rgb8, bgr8, mono8)"
            ));
        }
    };
    let row = w as usize * channels as usize;
    let step = msg.step as usize;
    if step < row {
        return Err(format!(
            "image step {step} is shorter than a row of {w} {} pixels ({row} bytes)",
            msg.encoding
        ));
    }
    if msg.data.len() != step * h as usize {
        return Err(format!(
            "image of {w}x{h} with step {step} needs {} bytes, has {}",
            step * h as usize,
            msg.data.len()
        ));
    }
    let mut out = RgbImage::new(w, h);
    for (y, line) in msg.data.chunks_exact(step).enumerate() {
        for x in 0..w as usize {
            let px = match msg.encoding.as_str() {
                "rgb8" => [line[x * 3], line[x * 3 + 1], line[x * 3 + 2]],
                "bgr8" => [line[x * 3 + 2], line[x * 3 + 1], line[x * 3]],
                _ => [line[x]; 3],
            };
            out.put_pixel(x as u32, y as u32, image::Rgb(px));
        }
    }
    Ok(out)
}

/// Decodes a compressed image (png or jpeg).
pub fn decode_compressed(msg: &CompressedImageMsg) -> Result<RgbImage, String> {
    let format = msg
        .format
        .split(';')
        .next()
        .unwrap_or("")
        .trim()
        .to_ascii_lowercase();
    let kind = match format.as_str() {
        "png" => image::ImageFormat::Png,
        "jpeg" | "jpg" => image::ImageFormat::Jpeg,
        other => {
            return Err(format!(
                "compressed image format `{other}` is not supported (png, jpeg)"
            ));
        }
    };
    image::load_from_memory_with_format(&msg.data, kind)
        .map(|img| img.to_rgb8())
        .map_err(|e| format!("compressed {format} image does not decode: {e}"))
}

/// Applies the crop and resize.
pub fn prepare(img: RgbImage, prep: ImagePrep) -> Result<RgbImage, String> {
    let img = match prep.crop_px {
        Some(c) if c > img.width() || c > img.height() => {
            return Err(format!(
                "cannot crop {c}x{c} from a {}x{} image",
                img.width(),
                img.height()
            ));
        }
        Some(c) => {
            imageops::crop_imm(&img, (img.width() - c) / 2, (img.height() - c) / 2, c, c).to_image()
        }
        None => img,
    };
    Ok(match prep.resize_px {
        Some(r) if r != img.width() || r != img.height() => {
            imageops::resize(&img, r, r, imageops::FilterType::Triangle)
        }
        _ => img,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use unbolt_schemas::HeaderMsg;

    fn raw(encoding: &str, w: u32, h: u32, step: u32, data: Vec<u8>) -> ImageMsg {
        ImageMsg {
            header: HeaderMsg::default(),
            height: h,
            width: w,
            encoding: encoding.into(),
            is_bigendian: 0,
            step,
            data,
        }
    }

    #[test]
    fn bgr_and_mono_become_rgb() {
        let bgr = decode_raw(&raw("bgr8", 1, 1, 3, vec![1, 2, 3])).unwrap();
        assert_eq!(bgr.get_pixel(0, 0).0, [3, 2, 1]);
        let mono = decode_raw(&raw("mono8", 2, 1, 4, vec![9, 8, 0, 0])).unwrap();
        assert_eq!(mono.get_pixel(1, 0).0, [8, 8, 8]);
    }

    #[test]
    fn wrong_sizes_and_encodings_are_named() {
        assert!(
            decode_raw(&raw("rgb8", 2, 2, 6, vec![0; 11]))
                .unwrap_err()
                .contains("needs 12 bytes")
        );
        assert!(
            decode_raw(&raw("rgb8", 2, 2, 5, vec![0; 10]))
                .unwrap_err()
                .contains("shorter than a row")
        );
        assert!(
            decode_raw(&raw("yuv422", 2, 2, 4, vec![0; 8]))
                .unwrap_err()
                .contains("yuv422")
        );
        let bad_png = CompressedImageMsg {
            header: HeaderMsg::default(),
            format: "png".into(),
            data: vec![1, 2, 3],
        };
        assert!(
            decode_compressed(&bad_png)
                .unwrap_err()
                .contains("does not decode")
        );
    }

    #[test]
    fn crop_then_resize() {
        let img = RgbImage::from_fn(10, 8, |x, y| image::Rgb([x as u8, y as u8, 0]));
        let out = prepare(
            img.clone(),
            ImagePrep {
                crop_px: Some(4),
                resize_px: None,
            },
        )
        .unwrap();
        assert_eq!(out.dimensions(), (4, 4));
        assert_eq!(out.get_pixel(0, 0).0, [3, 2, 0]);
        let out = prepare(
            img.clone(),
            ImagePrep {
                crop_px: Some(6),
                resize_px: Some(12),
            },
        )
        .unwrap();
        assert_eq!(out.dimensions(), (12, 12));
        assert!(
            prepare(
                img,
                ImagePrep {
                    crop_px: Some(9),
                    resize_px: None
                }
            )
            .is_err()
        );
    }
}
