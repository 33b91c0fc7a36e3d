//! The image preparation ingest applies, as a typed record: the `[ingest.image]` config
//! table, which ingest's manifest records and the model records as the preparation of
//! its training images (train and grounding read it back from either).

crate::params! {
    /// What to do to every image after decoding (the `[ingest.image]` config table).
    #[derive(Debug, Clone, Copy, PartialEq, Eq)]
    pub struct ImagePrep in "ingest.image" {
        /// Crop a centred square of this many pixels first (none: no crop).
        pub crop_px: Option<u32> = None; valid: crate::Valid::AtLeast(1.0),
        /// Then resize to this square size (triangle filter; none: no resize).
        pub resize_px: Option<u32> = None; valid: crate::Valid::AtLeast(1.0),
    }
}

impl std::fmt::Display for ImagePrep {
    /// As JSON, the way the records hold it: `{"crop_px":180,"resize_px":null}`.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let json = serde_json::to_string(self).map_err(|_| std::fmt::Error)?;
        f.write_str(&json)
    }
}
