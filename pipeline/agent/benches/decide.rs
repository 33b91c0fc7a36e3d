//! Per-step decision latency — encode one 64×64 camera image with the small network,
//! PSG, and the KL deviation test — and closed-loop evaluation episodes per second,
//! with a freshly initialised network (speed does not depend on the weights) and
//! operators from synthetic demonstrations.
//!
//! `cargo bench -p unbolt-agent --bench decide`

#![allow(missing_docs, clippy::unwrap_used)]

use criterion::{Criterion, criterion_group, criterion_main};
use ndarray::Array2;
use tch::{Device, nn};
use unbolt_agent::{AgentError, ExecParams, Ground, Grounding, Policy, run_episode};
use unbolt_learn::{ArchParams, LoadedModel, Vae};
use unbolt_run::Check;
use unbolt_schemas::{Primitive, Symbol};
use unbolt_sim::{RgbImage, SimParams, Simulator};
use unbolt_symbols::{
    DemoStep, EncoderRef, GmmParams, Observed, Operators, OperatorsFile, PlannerParams,
    build_matrices, fit_gmm, kl_divergence,
};

struct Bench {
    model: LoadedModel,
    operators: Operators,
}

impl Ground for Bench {
    fn operators(&self) -> &Operators {
        &self.operators
    }
    fn ground(&self, image: &RgbImage) -> Result<Grounding, AgentError> {
        let mu = self.model.encode_rgb(&image.data, Device::Cpu)?;
        let grounded = self.operators.ground_familiar(&mu)?;
        Ok(Grounding::new(mu, grounded))
    }
}

fn setup() -> Bench {
    tch::manual_seed(0);
    let arch = ArchParams::default();
    let vs = nn::VarStore::new(Device::Cpu);
    let vae = Vae::new(&vs.root(), &arch).unwrap();
    let model = LoadedModel {
        vs,
        vae,
        arch: arch.clone(),
        hash: "bench".into(),
        data: None,
    };
    // Operators over 4 clusters fitted on latents of rendered images.
    let mut latents = Vec::new();
    for i in 0..200 {
        let mut sim = Simulator::start(&SimParams::default().checked().unwrap(), 5, i).unwrap();
        if let unbolt_sim::Observation::Image(img) = sim.apply(Primitive::Approach) {
            latents.extend(
                model
                    .encode_rgb(&img.data, Device::Cpu)
                    .unwrap()
                    .iter()
                    .map(|v| f64::from(*v)),
            );
        }
    }
    let n = latents.len() / arch.latent_dim as usize;
    let points = Array2::from_shape_vec((n, arch.latent_dim as usize), latents).unwrap();
    let gmm = fit_gmm(
        &points,
        4,
        &GmmParams {
            reg_covariance: 1e-2,
            ..GmmParams::default()
        },
        0,
    )
    .unwrap();
    let step = |a: Option<Primitive>, o| DemoStep {
        action: a,
        observed: o,
    };
    let demos: Vec<_> = (0..40)
        .map(|i| {
            let mut d = vec![
                step(None, Observed::Symbol(Symbol::S0)),
                step(Some(Primitive::Approach), Observed::Image(i % 4)),
            ];
            if i % 4 != 1 {
                d.push(step(Some(Primitive::Mate), Observed::Image(1)));
            }
            d.push(step(Some(Primitive::Insert), Observed::Symbol(Symbol::S1)));
            d
        })
        .collect();
    let m = build_matrices(4, &demos).unwrap();
    let file = OperatorsFile::new(
        &m,
        gmm,
        EncoderRef {
            path: "model".into(),
            hash: "bench".into(),
        },
        serde_json::json!({}),
    );
    Bench {
        model,
        operators: Operators::from_file(file).unwrap(),
    }
}

fn bench_decide(c: &mut Criterion) {
    tch::set_num_threads(2);
    let b = setup();
    let mut sim = Simulator::start(&SimParams::default().checked().unwrap(), 9, 0).unwrap();
    let unbolt_sim::Observation::Image(img) = sim.apply(Primitive::Approach) else {
        panic!()
    };
    let predicted = b.operators.space().one_hot(1);
    c.bench_function("decision_encode_psg_kl_64px", |bench| {
        bench.iter(|| {
            let g = b.ground(&img).unwrap();
            kl_divergence(g.distribution.view(), predicted.view(), 1e-3)
        })
    });
    let mut index = 0;
    let sim_params = SimParams::default().checked().unwrap();
    let (exec, planner) = (
        ExecParams::default().checked().unwrap(),
        PlannerParams::default().checked().unwrap(),
    );
    c.bench_function("evaluation_episode_ours_static", |bench| {
        bench.iter(|| {
            index += 1;
            let mut sim = Simulator::start(&sim_params, 1000, index).unwrap();
            run_episode(&mut sim, Policy::Ours, Some(&b), &exec, &planner).unwrap()
        })
    });
}

criterion_group!(benches, bench_decide);
criterion_main!(benches);
