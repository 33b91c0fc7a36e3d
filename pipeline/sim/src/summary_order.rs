//! Deterministic MCAP summaries: the mcap writer repeats schemas and channels in the
//! summary section in hash-map order, so this puts them in id order after the fact.

use std::io::{Read, Seek, Write};

use crate::SimError;

/// MCAP opcodes used below (MCAP specification, "Records").
const OP_FOOTER: u8 = 0x02;
const OP_SCHEMA: u8 = 0x03;
const OP_CHANNEL: u8 = 0x04;
/// Footer record: opcode, length, summary_start, summary_offset_start, summary_crc.
const FOOTER_LEN: u64 = 1 + 8 + 8 + 8 + 4;
const MAGIC_LEN: u64 = 8;

/// Puts the schema and channel records of a finished file's summary section in id
/// order and updates the summary CRC.
///
/// The mcap writer repeats schemas and channels in the summary in hash-map order, which
/// changes from run to run; the same seed must give the same bytes. Reordering records
/// within their groups keeps every group's start and length, so only the CRC changes.
pub fn canonicalise_summary<F: Read + Write + Seek>(file: &mut F) -> Result<(), SimError> {
    use std::io::SeekFrom;
    let io = |e: std::io::Error| {
        SimError::from(unbolt_run::ArtifactError::Write {
            path: "<mcap summary>".into(),
            source: e,
        })
    };
    let end = file.seek(SeekFrom::End(0)).map_err(io)?;
    let footer_at = end
        .checked_sub(MAGIC_LEN + FOOTER_LEN)
        .ok_or_else(|| SimError::Cdr("MCAP file too short".into()))?;
    let mut footer = [0u8; FOOTER_LEN as usize];
    file.seek(SeekFrom::Start(footer_at)).map_err(io)?;
    file.read_exact(&mut footer).map_err(io)?;
    let read_u64 = |b: &[u8]| u64::from_le_bytes(b.try_into().unwrap_or([0; 8]));
    if footer[0] != OP_FOOTER {
        return Err(SimError::Cdr("MCAP footer not found".into()));
    }
    let summary_start = read_u64(&footer[9..17]);
    if summary_start == 0 {
        return Ok(());
    }
    let mut summary = vec![0u8; (footer_at - summary_start) as usize];
    file.seek(SeekFrom::Start(summary_start)).map_err(io)?;
    file.read_exact(&mut summary).map_err(io)?;

    // Split into records; sort each run of schema or channel records by their id.
    let mut records: Vec<&[u8]> = Vec::new();
    let mut at = 0usize;
    while at + 9 <= summary.len() {
        let len = read_u64(&summary[at + 1..at + 9]) as usize;
        let next = at + 9 + len;
        if next > summary.len() {
            return Err(SimError::Cdr(
                "MCAP summary record overruns the section".into(),
            ));
        }
        records.push(&summary[at..next]);
        at = next;
    }
    let mut sorted: Vec<u8> = Vec::with_capacity(summary.len());
    let mut i = 0;
    while i < records.len() {
        let op = records[i][0];
        let mut j = i;
        while j < records.len() && records[j][0] == op {
            j += 1;
        }
        let mut group = records[i..j].to_vec();
        if op == OP_SCHEMA || op == OP_CHANNEL {
            group.sort_by_key(|r| u16::from_le_bytes([r[9], r[10]]));
        }
        group.iter().for_each(|r| sorted.extend_from_slice(r));
        i = j;
    }
    sorted.extend_from_slice(&summary[at..]);

    let mut crc = crc32fast::Hasher::new();
    crc.update(&sorted);
    crc.update(&footer[..FOOTER_LEN as usize - 4]);
    footer[FOOTER_LEN as usize - 4..].copy_from_slice(&crc.finalize().to_le_bytes());
    file.seek(SeekFrom::Start(summary_start)).map_err(io)?;
    file.write_all(&sorted).map_err(io)?;
    file.write_all(&footer).map_err(io)?;
    file.flush().map_err(io)?;
    Ok(())
}
