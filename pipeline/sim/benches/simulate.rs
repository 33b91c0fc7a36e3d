//! Episodes per second for simulate + record (expert demonstration, rendering, CDR,
//! zstd MCAP), at the CPU default 64×64 and the paper's 256×256, rgb8 and png.
//!
//! `cargo bench -p unbolt-sim --bench simulate`

#![allow(missing_docs, clippy::unwrap_used)]

use std::io::Cursor;

use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use unbolt_schemas::Topics;
use unbolt_sim::{ImageEncoding, McapRecorder, SimParams, demonstrate};

const EPISODES: u64 = 32;

fn simulate_and_record(params: &SimParams) -> usize {
    let mut rec = McapRecorder::new(
        Cursor::new(Vec::new()),
        &Topics::default(),
        params.camera.encoding,
        1 << 20,
    )
    .unwrap();
    let checked = unbolt_run::Check::checked(params.clone()).unwrap();
    for i in 0..EPISODES {
        let log = demonstrate(&checked, 0.0, 0, i).unwrap();
        rec.write_episode(&log, 1_000_000_000_000 + i * 120_000_000_000)
            .unwrap();
    }
    rec.finish().unwrap().into_inner().len()
}

fn bench(c: &mut Criterion) {
    let mut group = c.benchmark_group("simulate+record");
    group.throughput(Throughput::Elements(EPISODES));
    group.sample_size(10);
    for px in [64u32, 256] {
        for encoding in [ImageEncoding::Rgb8, ImageEncoding::Png] {
            let mut params = SimParams::default();
            params.camera.resolution_px = px;
            params.camera.encoding = encoding;
            let id = BenchmarkId::new(format!("{encoding:?}").to_lowercase(), format!("{px}px"));
            group.bench_with_input(id, &params, |b, p| b.iter(|| simulate_and_record(p)));
        }
    }
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
