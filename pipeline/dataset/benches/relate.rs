//! `relate` at scale: classes, class relations and the closed-form pair counts for one
//! million images (430 000 synthetic episodes of the paper's four types plus retries),
//! and the pairs sample at the default cap.
//!
//! `cargo bench -p unbolt-dataset --bench relate`

#![allow(missing_docs, clippy::unwrap_used)]

use std::collections::HashMap;

use criterion::{Criterion, criterion_group, criterion_main};
use unbolt_dataset::{class_relations, classify, demonstration_steps, pair_counts, pairs};
use unbolt_schemas::{SequenceType, StepRow};

/// Steps of `episodes` demonstrations cycling through typical sequence types.
fn synthetic(episodes: usize) -> (Vec<StepRow>, HashMap<String, SequenceType>) {
    let kinds = ["AID", "AMID", "APID", "APMID", "AMMID", "APPID"];
    let mut steps = Vec::new();
    let mut types = HashMap::new();
    let mut image = 0u64;
    for e in 0..episodes {
        let ty = kinds[e % kinds.len()];
        let id = format!("ep-{e:07}");
        let demonstration = demonstration_steps(&id, ty, image);
        image += demonstration
            .iter()
            .filter(|s| s.image_id.is_some())
            .count() as u64;
        steps.extend(demonstration);
        types.insert(id, ty.parse().unwrap());
    }
    (steps, types)
}

fn bench(c: &mut Criterion) {
    let (steps, types) = synthetic(430_000);
    let images = steps.iter().filter(|s| s.image_id.is_some()).count();
    eprintln!("relate bench: {images} images");
    let mut group = c.benchmark_group("relate");
    group.sample_size(10);
    group.bench_function("classify+class_relations 1M images", |b| {
        b.iter(|| {
            let classes = classify(&steps, &types, unbolt_dataset::Retries::Distinct);
            pair_counts(&class_relations(&classes))
        })
    });
    let classes = classify(&steps, &types, unbolt_dataset::Retries::Distinct);
    let relations = class_relations(&classes);
    group.bench_function("pairs sample, cap 1M", |b| {
        b.iter(|| pairs(&classes, &relations, 1_000_000, 0).0.len())
    });
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
