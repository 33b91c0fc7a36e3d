//! What other ROS 2 software writes that unbolt's own writer does not: type names in the
//! older spelling (`sensor_msgs/Image`), payloads compressed one message at a time
//! (rosbag2's `compression_mode: message`), and encodings ingest cannot read, refused
//! with what to do instead.

use std::borrow::Cow;
use std::io::Read;

/// The first bytes of a zstd frame. A CDR payload starts with its encapsulation header
/// (`00 00` or `00 01`, then options), never with these.
const ZSTD_MAGIC: [u8; 4] = [0x28, 0xb5, 0x2f, 0xfd];

/// The largest payload a compressed message may expand to (a 4K rgba16 frame fits).
pub(crate) const MAX_PAYLOAD_BYTES: u64 = 1 << 28;

/// `pkg/Type` → `pkg/msg/Type`; a name that already has its interface kind (or is not
/// of that form) is returned as it is.
pub fn normalize_type(name: &str) -> Cow<'_, str> {
    match name.split('/').collect::<Vec<_>>().as_slice() {
        [pkg, ty] if !pkg.is_empty() && !ty.is_empty() => Cow::Owned(format!("{pkg}/msg/{ty}")),
        _ => Cow::Borrowed(name),
    }
}

/// Whether `payload` is a zstd frame (rosbag2's per-message compression).
pub(crate) fn is_compressed(payload: &[u8]) -> bool {
    payload.starts_with(&ZSTD_MAGIC)
}

/// The CDR payload of a message: decompressed when it is a zstd frame, bounded by
/// [`MAX_PAYLOAD_BYTES`] so that a forged frame header cannot exhaust memory.
pub(crate) fn payload(data: &[u8]) -> Result<Cow<'_, [u8]>, String> {
    if !is_compressed(data) {
        return Ok(Cow::Borrowed(data));
    }
    let decoder =
        zstd::stream::read::Decoder::new(data).map_err(|e| format!("zstd payload: {e}"))?;
    let mut out = Vec::new();
    decoder
        .take(MAX_PAYLOAD_BYTES + 1)
        .read_to_end(&mut out)
        .map_err(|e| format!("zstd-compressed payload does not decompress: {e}"))?;
    if out.len() as u64 > MAX_PAYLOAD_BYTES {
        return Err(format!(
            "zstd-compressed payload expands past {MAX_PAYLOAD_BYTES} bytes"
        ));
    }
    Ok(Cow::Owned(out))
}

/// Why a channel's encoding cannot be ingested, and what to do; `None` for CDR.
pub fn unsupported_encoding(profile: &str, message_encoding: &str) -> Option<String> {
    if profile == "ros1" || message_encoding == "ros1" {
        return Some(
            "is a ROS 1 bag (profile ros1); convert it to ROS 2 MCAP first, e.g. `rosbags-convert --src in.bag --dst out` (pip install rosbags)".into(),
        );
    }
    match message_encoding {
        "cdr" => None,
        "json" | "protobuf" | "flatbuffer" => Some(format!(
            "carries {message_encoding} messages; ingest reads ROS 2 CDR (`ros2 bag record`, mcap-ros2-support, rosbags). Re-record or convert the camera topic to sensor_msgs/msg/Image or CompressedImage as CDR"
        )),
        other => Some(format!(
            "has message encoding `{other}`, which is not CDR; ingest reads ROS 2 CDR only"
        )),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn older_type_names_get_their_msg() {
        assert_eq!(normalize_type("sensor_msgs/Image"), "sensor_msgs/msg/Image");
        assert_eq!(
            normalize_type("sensor_msgs/msg/Image"),
            "sensor_msgs/msg/Image"
        );
        assert_eq!(normalize_type("Image"), "Image");
        assert_eq!(normalize_type(""), "");
    }

    #[test]
    fn zstd_payloads_are_decompressed_and_cdr_left_alone() {
        let cdr = [0u8, 1, 0, 0, 7, 7];
        assert!(matches!(payload(&cdr).unwrap(), Cow::Borrowed(_)));
        let packed = zstd::bulk::compress(&cdr, 3).unwrap();
        assert!(is_compressed(&packed));
        assert_eq!(payload(&packed).unwrap().as_ref(), &cdr);
        let mut broken = packed.clone();
        broken.truncate(6);
        assert!(
            payload(&broken)
                .unwrap_err()
                .contains("does not decompress")
        );
    }

    #[test]
    fn unsupported_encodings_say_what_to_do() {
        assert!(unsupported_encoding("ros2", "cdr").is_none());
        assert!(
            unsupported_encoding("ros1", "ros1")
                .unwrap()
                .contains("rosbags-convert")
        );
        // Every refusal but ROS 1's mentions CDR: the JSON one must name what it found.
        let json = unsupported_encoding("", "json").unwrap();
        assert!(
            json.contains("carries json messages") && json.contains("CDR"),
            "{json}"
        );
        assert!(
            unsupported_encoding("ros2", "wrong_format")
                .unwrap()
                .contains("wrong_format")
        );
    }
}
