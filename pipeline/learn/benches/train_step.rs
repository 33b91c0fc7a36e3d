//! Training throughput of the augmented VAE: one optimiser step on a batch of pairs
//! (both forward passes, the pair loss, backward, Adam), for the small preset at the
//! training batch size and the paper preset at a small batch (it is slow on a CPU), each
//! in fp32 and with bf16 autocast (`train.precision`), each contiguous and channels-last
//! (`train.memory_format`).
//! Compare with `benches/reference_vae.py`, the same network and step in PyTorch.
//!
//! `cargo bench -p unbolt-learn --bench train_step` (UNBOLT_BENCH_DEVICE=cuda on a GPU)

#![allow(missing_docs, clippy::unwrap_used)]

use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use tch::nn::OptimizerConfig;
use tch::{Device, Kind, Tensor, nn};
use unbolt_learn::{
    ArchParams, LossParams, MemoryFormat, Precision, Preset, Vae, laid_out, pair_pass,
    vars_channels_last,
};
use unbolt_schemas::Vocabulary;

fn device() -> Device {
    match std::env::var("UNBOLT_BENCH_DEVICE").as_deref() {
        Ok("cuda") => Device::Cuda(0),
        _ => Device::Cpu,
    }
}

fn bench(c: &mut Criterion) {
    let mut group = c.benchmark_group("train_step");
    group.sample_size(10);
    let device = device();
    eprintln!(
        "train_step bench on {device:?}, {} libtorch threads",
        tch::get_num_threads()
    );
    let cases = [(Preset::Small, 24i64), (Preset::Paper, 2)]
        .into_iter()
        .flat_map(|c| [Precision::Fp32, Precision::Bf16].map(|p| (c.0, c.1, p)))
        .flat_map(|c| {
            [MemoryFormat::Contiguous, MemoryFormat::ChannelsLast].map(|f| (c.0, c.1, c.2, f))
        });
    for (preset, pairs, precision, format) in cases {
        tch::manual_seed(0);
        let arch = ArchParams::preset(preset);
        let vs = nn::VarStore::new(device);
        let vae = Vae::new(&vs.root(), &arch).unwrap();
        if format == MemoryFormat::ChannelsLast {
            vars_channels_last(&vs).unwrap();
        }
        let mut opt = nn::Adam::default().build(&vs, 1e-4).unwrap();
        let px = arch.input_px;
        let x1 = laid_out(
            &Tensor::rand([pairs, 3, px, px], (Kind::Float, device)),
            format,
        );
        let x2 = laid_out(
            &Tensor::rand([pairs, 3, px, px], (Kind::Float, device)),
            format,
        );
        let rel =
            Tensor::from_slice(&(0..pairs).map(|i| i % 3).collect::<Vec<i64>>()).to_device(device);
        let loss = LossParams::default();
        group.throughput(Throughput::Elements(2 * pairs as u64));
        group.bench_function(
            BenchmarkId::new(
                format!("{preset:?}").to_lowercase(),
                format!("{pairs} pairs {} {}", precision.name(), format.name()),
            ),
            |b| {
                b.iter(|| {
                    let (t, _, _) =
                        pair_pass(&vae, &x1, &x2, &rel, &loss, true, precision).unwrap();
                    opt.backward_step(&t.total);
                    t.total.double_value(&[])
                })
            },
        );
    }
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
