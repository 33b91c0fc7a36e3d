//! Camera messages to the dataset's one pixel format: decode `sensor_msgs` Image (rgb8,
//! bgr8, mono8) or CompressedImage (png, jpeg, bare or as image_transport names them), check sizes, then an optional centre crop
//! and resize (the paper crops 180×180 and resizes to 256×256).

use image::{RgbImage, imageops};
use unbolt_schemas::{CompressedImageMsg, ImageMsg};

pub use unbolt_schemas::ImagePrep;

/// Why a camera message is not a usable image.
#[derive(Debug, thiserror::Error)]
pub enum ImageError {
    /// A side of zero pixels.
    #[error("image is {width}x{height}")]
    Empty {
        /// Width in pixels.
        width: u32,
        /// Height in pixels.
        height: u32,
    },
    /// An encoding of `sensor_msgs/msg/Image` that ingest does not read.
    #[error(
        "image encoding `{0}` is not supported (rgb8, bgr8, mono8, rgba8, bgra8; mono16 and 16UC1 with ingest.source.mono16_max set)"
    )]
    RawEncoding(String),
    /// The row stride is shorter than a row.
    #[error("image step {step} is shorter than a row of {width} {encoding} pixels ({row} bytes)")]
    ShortStep {
        /// The stride in bytes.
        step: usize,
        /// Width in pixels.
        width: u32,
        /// The encoding.
        encoding: String,
        /// Bytes in one row.
        row: usize,
    },
    /// The buffer's length does not match the header.
    #[error("image of {width}x{height} with step {step} needs {needed} bytes, has {has}")]
    Size {
        /// Width in pixels.
        width: u32,
        /// Height in pixels.
        height: u32,
        /// The stride in bytes.
        step: usize,
        /// Bytes the header implies.
        needed: usize,
        /// Bytes in the buffer.
        has: usize,
    },
    /// A `CompressedImage` format other than png and jpeg.
    #[error(
        "compressed image format `{0}` is not supported: ingest reads png and jpeg, bare (`png`) or as image_transport writes them (`bgr8; jpeg compressed bgr8`, `rgb8; png compressed bgr8`, mono8 and 16-bit sources too); compressedDepth (depth images) and theora (a stream of its own message type) are not read"
    )]
    CompressedFormat(String),
    /// The compressed bytes do not decode.
    #[error("compressed {format} image does not decode: {source}")]
    Compressed {
        /// The format (png or jpeg).
        format: String,
        /// The decoder's error.
        #[source]
        source: image::ImageError,
    },
    /// The crop is larger than the image.
    #[error("cannot crop {crop_px}x{crop_px} from a {width}x{height} image")]
    Crop {
        /// The configured crop.
        crop_px: u32,
        /// Width in pixels.
        width: u32,
        /// Height in pixels.
        height: u32,
    },
}

/// Decodes an uncompressed image, checking that its buffer matches its header: rgb8,
/// bgr8, mono8, rgba8 and bgra8 (alpha dropped); 16-bit mono needs a scale
/// ([`decode_raw_scaled`]).
pub fn decode_raw(msg: ImageMsg) -> Result<RgbImage, ImageError> {
    decode_raw_scaled(msg, None)
}

/// The pixel layout of a raw encoding: bytes per pixel, and how to read one.
#[derive(Debug, Clone, Copy)]
enum Layout {
    Rgb,
    Bgr,
    Rgba,
    Bgra,
    Mono8,
    /// 16-bit mono, scaled so that this value is white; big-endian or not.
    Mono16 {
        max: u16,
        big_endian: bool,
    },
}

impl Layout {
    fn bytes(self) -> usize {
        match self {
            Self::Rgb | Self::Bgr => 3,
            Self::Rgba | Self::Bgra => 4,
            Self::Mono8 => 1,
            Self::Mono16 { .. } => 2,
        }
    }

    fn pixel(self, p: &[u8]) -> [u8; 3] {
        match self {
            Self::Rgb | Self::Rgba => [p[0], p[1], p[2]],
            Self::Bgr | Self::Bgra => [p[2], p[1], p[0]],
            Self::Mono8 => [p[0]; 3],
            Self::Mono16 { max, big_endian } => {
                let v = if big_endian {
                    u16::from_be_bytes([p[0], p[1]])
                } else {
                    u16::from_le_bytes([p[0], p[1]])
                };
                let scaled = (u32::from(v.min(max)) * 255 / u32::from(max.max(1))) as u8;
                [scaled; 3]
            }
        }
    }
}

/// [`decode_raw`], and 16-bit mono (`mono16`, `16UC1`) scaled so that `mono16_max` is
/// white; without a scale 16-bit images are refused (no one scale fits every camera).
/// Takes the message by value: plain rgb8 keeps its buffer, with no copy.
pub fn decode_raw_scaled(msg: ImageMsg, mono16_max: Option<u16>) -> Result<RgbImage, ImageError> {
    let (w, h) = (msg.width, msg.height);
    if w == 0 || h == 0 {
        return Err(ImageError::Empty {
            width: w,
            height: h,
        });
    }
    let layout = match (msg.encoding.as_str(), mono16_max) {
        ("rgb8" | "8UC3", _) => Layout::Rgb,
        ("bgr8", _) => Layout::Bgr,
        ("rgba8" | "8UC4", _) => Layout::Rgba,
        ("bgra8", _) => Layout::Bgra,
        ("mono8" | "8UC1", _) => Layout::Mono8,
        ("mono16" | "16UC1", Some(max)) => Layout::Mono16 {
            max,
            big_endian: msg.is_bigendian != 0,
        },
        (other, _) => return Err(ImageError::RawEncoding(other.to_owned())),
    };
    let row = w as usize * layout.bytes();
    let step = msg.step as usize;
    if step < row {
        return Err(ImageError::ShortStep {
            step,
            width: w,
            encoding: msg.encoding.clone(),
            row,
        });
    }
    let needed = step.saturating_mul(h as usize);
    if msg.data.len() != needed {
        return Err(ImageError::Size {
            width: w,
            height: h,
            step,
            needed,
            has: msg.data.len(),
        });
    }
    if matches!(layout, Layout::Rgb) && step == row {
        // Already what the dataset stores: the buffer itself, no per-pixel work.
        return RgbImage::from_raw(w, h, msg.data).ok_or(ImageError::Empty {
            width: w,
            height: h,
        });
    }
    let mut out = Vec::with_capacity(w as usize * h as usize * 3);
    for line in msg.data.chunks_exact(step) {
        for p in line[..row].chunks_exact(layout.bytes()) {
            out.extend_from_slice(&layout.pixel(p));
        }
    }
    // The buffer has w × h pixels by construction; from_raw checks it once more.
    RgbImage::from_raw(w, h, out).ok_or(ImageError::Empty {
        width: w,
        height: h,
    })
}

/// How a `CompressedImage` is to be decoded: its codec, and whether the file's first
/// and third channels hold blue and red the other way round.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CompressedFormat {
    /// png or jpeg.
    pub codec: image::ImageFormat,
    /// The bytes compressed were RGB where the encoder took them for BGR.
    pub swap_red_blue: bool,
}

/// Parses a `CompressedImage.format`: a bare codec (`png`, `jpeg`, `jpg`), or the
/// image_transport form `<source encoding>; <codec> compressed <encoding compressed>`
/// (`bgr8; jpeg compressed bgr8`, `rgb8; png compressed bgr8`, `mono16; png compressed
/// mono16`). compressed_image_transport hands OpenCV's encoder the image in the encoding
/// after "compressed", and OpenCV takes 3-channel data for BGR: with `bgr8` (what it
/// writes for every colour source) the file is an ordinary colour image; with `rgb8`
/// (what other writers may put) red and blue are swapped in the file, and swapped back
/// after decoding.
pub fn parse_compressed_format(format: &str) -> Result<CompressedFormat, ImageError> {
    let unsupported = || ImageError::CompressedFormat(format.to_owned());
    let lower = format.trim().to_ascii_lowercase();
    let codec_of = |name: &str| match name {
        "png" => Some(image::ImageFormat::Png),
        "jpeg" | "jpg" => Some(image::ImageFormat::Jpeg),
        _ => None,
    };
    let Some((_source, transport)) = lower.split_once(';') else {
        let codec = codec_of(&lower).ok_or_else(unsupported)?;
        return Ok(CompressedFormat {
            codec,
            swap_red_blue: false,
        });
    };
    let words: Vec<&str> = transport.split_whitespace().collect();
    match words.as_slice() {
        [codec] | [codec, "compressed"] => Ok(CompressedFormat {
            codec: codec_of(codec).ok_or_else(unsupported)?,
            swap_red_blue: false,
        }),
        [codec, "compressed", encoded] => {
            let codec = codec_of(codec).ok_or_else(unsupported)?;
            let swap_red_blue = match *encoded {
                "bgr8" | "bgr16" | "bgra8" | "bgra16" | "mono8" | "mono16" | "8uc1" | "16uc1" => {
                    false
                }
                "rgb8" | "rgb16" | "rgba8" | "rgba16" => true,
                _ => return Err(unsupported()),
            };
            Ok(CompressedFormat {
                codec,
                swap_red_blue,
            })
        }
        _ => Err(unsupported()),
    }
}

/// Decodes a compressed image (png or jpeg; [`parse_compressed_format`]).
pub fn decode_compressed(msg: &CompressedImageMsg) -> Result<RgbImage, ImageError> {
    let parsed = parse_compressed_format(&msg.format)?;
    let mut img = image::load_from_memory_with_format(&msg.data, parsed.codec)
        .map(|img| img.to_rgb8())
        .map_err(|source| ImageError::Compressed {
            format: msg.format.clone(),
            source,
        })?;
    if parsed.swap_red_blue {
        for p in img.pixels_mut() {
            p.0.swap(0, 2);
        }
    }
    Ok(img)
}

/// Applies the crop and resize (for callers that report problems as text: the agent's
/// grounding; [`ImageError::Crop`] has no cause to lose).
pub fn prepare(img: RgbImage, prep: ImagePrep) -> Result<RgbImage, String> {
    crop_and_resize(img, prep).map_err(|e| e.to_string())
}

/// Applies the crop and resize; fails only when the crop does not fit.
pub fn crop_and_resize(img: RgbImage, prep: ImagePrep) -> Result<RgbImage, ImageError> {
    let img = match prep.crop_px {
        Some(c) if c > img.width() || c > img.height() => {
            return Err(ImageError::Crop {
                crop_px: c,
                width: img.width(),
                height: img.height(),
            });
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
        let bgr = decode_raw(raw("bgr8", 1, 1, 3, vec![1, 2, 3])).unwrap();
        assert_eq!(bgr.get_pixel(0, 0).0, [3, 2, 1]);
        let mono = decode_raw(raw("mono8", 2, 1, 4, vec![9, 8, 0, 0])).unwrap();
        assert_eq!(mono.get_pixel(1, 0).0, [8, 8, 8]);
    }

    #[test]
    fn alpha_is_dropped_and_16_bit_mono_needs_its_scale() {
        let rgba = decode_raw(raw("rgba8", 1, 1, 4, vec![1, 2, 3, 255])).unwrap();
        assert_eq!(rgba.get_pixel(0, 0).0, [1, 2, 3]);
        let bgra = decode_raw(raw("bgra8", 2, 1, 8, vec![1, 2, 3, 0, 4, 5, 6, 0])).unwrap();
        assert_eq!(bgra.get_pixel(1, 0).0, [6, 5, 4]);
        // Padded rgb8 rows: the padding is not pixels.
        let padded = decode_raw(raw("rgb8", 1, 2, 4, vec![1, 2, 3, 99, 4, 5, 6, 99])).unwrap();
        assert_eq!(padded.into_raw(), vec![1, 2, 3, 4, 5, 6]);

        let mut mono16 = raw("mono16", 3, 1, 6, vec![0, 0, 0xe8, 0x03, 0xff, 0xff]);
        let err = decode_raw(mono16.clone()).unwrap_err().to_string();
        assert!(err.contains("mono16_max"), "{err}");
        // Little-endian 0, 1000, 65535 with 2000 as white: 0, 127, 255 (clamped).
        let img = decode_raw_scaled(mono16.clone(), Some(2000)).unwrap();
        let grey: Vec<u8> = img.pixels().map(|p| p.0[0]).collect();
        assert_eq!(grey, vec![0, 127, 255]);
        mono16.is_bigendian = 1;
        mono16.data = vec![0, 0, 0x03, 0xe8, 0, 0];
        let img = decode_raw_scaled(mono16.clone(), Some(2000)).unwrap();
        assert_eq!(img.get_pixel(1, 0).0, [127; 3]);
    }

    #[test]
    fn wrong_sizes_and_encodings_are_named() {
        assert!(
            decode_raw(raw("rgb8", 2, 2, 6, vec![0; 11]))
                .unwrap_err()
                .to_string()
                .contains("needs 12 bytes")
        );
        assert!(
            decode_raw(raw("rgb8", 2, 2, 5, vec![0; 10]))
                .unwrap_err()
                .to_string()
                .contains("shorter than a row")
        );
        assert!(
            decode_raw(raw("yuv422", 2, 2, 4, vec![0; 8]))
                .unwrap_err()
                .to_string()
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
                .to_string()
                .contains("does not decode")
        );
    }

    #[test]
    fn image_transport_formats_are_parsed_as_the_transport_writes_them() {
        let parsed = |f: &str| parse_compressed_format(f).map(|c| (c.codec, c.swap_red_blue));
        use image::ImageFormat::{Jpeg, Png};
        for (format, expected) in [
            ("png", (Png, false)),
            ("JPEG", (Jpeg, false)),
            ("bgr8; jpeg compressed bgr8", (Jpeg, false)),
            ("rgb8; jpeg compressed bgr8", (Jpeg, false)),
            ("rgb8; png compressed bgr8", (Png, false)),
            ("mono16; png compressed mono16", (Png, false)),
            ("rgb8; png compressed rgb8", (Png, true)),
            ("bgr8; jpeg", (Jpeg, false)),
        ] {
            assert_eq!(parsed(format).unwrap(), expected, "{format}");
        }
        for format in [
            "16UC1; compressedDepth png",
            "32FC1; compressedDepth",
            "theora",
            "bgr8; webp compressed bgr8",
            "bgr8; jpeg compressed yuv422",
            "",
        ] {
            let err = parse_compressed_format(format).unwrap_err().to_string();
            assert!(
                err.contains(&format!("`{format}` is not supported"))
                    && err.contains("compressedDepth"),
                "{format}: {err}"
            );
        }
    }

    #[test]
    fn an_rgb8_payload_is_decoded_with_red_and_blue_in_place() {
        // A red pixel compressed from RGB bytes taken for BGR: the file holds it blue.
        let as_stored = RgbImage::from_pixel(2, 2, image::Rgb([0, 0, 255]));
        let mut png = Vec::new();
        as_stored
            .write_to(&mut std::io::Cursor::new(&mut png), image::ImageFormat::Png)
            .unwrap();
        let msg = |format: &str| CompressedImageMsg {
            header: HeaderMsg::default(),
            format: format.into(),
            data: png.clone(),
        };
        let red = decode_compressed(&msg("rgb8; png compressed rgb8")).unwrap();
        assert_eq!(red.get_pixel(0, 0).0, [255, 0, 0]);
        let blue = decode_compressed(&msg("bgr8; png compressed bgr8")).unwrap();
        assert_eq!(blue.get_pixel(0, 0).0, [0, 0, 255]);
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
