//! Arbitrary bytes as an MCAP file through ingest's per-file path: magic and record
//! framing, chunk decompression (zstd, lz4 refused), schemas and channels, the check of
//! each topic's type, CDR decoding of every message, the episode assembler, raw and
//! compressed image decoding, crop and resize, and the images' Parquet part.
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    unbolt_fuzz::ingest(data);
});
