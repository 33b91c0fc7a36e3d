//! A list of messages on ingest's topics (see `unbolt_fuzz::structured_to_mcap`),
//! written as a valid MCAP file and run through ingest: the mutations land in the CDR
//! payloads and the order of messages, so they reach the decoders of every message
//! type, the episode state machine and the image decoders (rgb8/bgr8/mono8, png, jpeg)
//! instead of stopping at the MCAP framing.
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Some(mcap) = unbolt_fuzz::structured_to_mcap(data) {
        unbolt_fuzz::ingest(&mcap);
    }
});
