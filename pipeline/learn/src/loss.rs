//! The augmented VAE's loss (paper Equ. 1–3):
//! L(I₁, I₂) = ½(L_vae(I₁) + L_vae(I₂)) + α·L_r(z₁, z₂), with
//! L_vae = reconstruction + β·KL and L_r the relation loss on the L1 distance of the two
//! latents: the distance itself for inclusive pairs, max(0, d_m − d) for independent
//! ones and max(0, 2·d_m − d) for exclusive ones.
//!
//! Choices the paper leaves open, fixed here: the reconstruction term is the squared
//! error summed over pixels and channels (a Gaussian log-likelihood up to constants),
//! the KL is against N(0, I) summed over latent dimensions, both averaged over the
//! batch; L_r uses the posterior means μ (the latents that clustering later sees).

use tch::{Kind, Tensor};
use unbolt_schemas::Relation;

pub use unbolt_params::LossParams;

/// The code of a relation in a batch's relation tensor.
pub fn relation_code(relation: Relation) -> i64 {
    match relation {
        Relation::Inclusive => 0,
        Relation::Exclusive => 1,
        Relation::Independent => 2,
    }
}

/// Reconstruction and KL terms of L_vae, each averaged over the batch.
pub fn vae_terms(x: &Tensor, recon: &Tensor, mu: &Tensor, logvar: &Tensor) -> (Tensor, Tensor) {
    let n = x.size()[0] as f64;
    let reconstruction = (recon - x).square().sum(Kind::Float) / n;
    let kl = (logvar + 1.0 - mu.square() - logvar.exp()).sum(Kind::Float) * (-0.5 / n);
    (reconstruction, kl)
}

/// L_r averaged over the batch; `relation` holds one [`relation_code`] per pair.
pub fn relation_loss(z1: &Tensor, z2: &Tensor, relation: &Tensor, margin_dm: f64) -> Tensor {
    let d = (z1 - z2)
        .abs()
        .sum_dim_intlist(&[1i64][..], false, Kind::Float);
    let inclusive = relation
        .eq(relation_code(Relation::Inclusive))
        .to_kind(Kind::Float);
    let exclusive = relation
        .eq(relation_code(Relation::Exclusive))
        .to_kind(Kind::Float);
    let independent = relation
        .eq(relation_code(Relation::Independent))
        .to_kind(Kind::Float);
    let per_pair = &inclusive * &d
        + &independent * (-&d + margin_dm).relu()
        + &exclusive * (-&d + 2.0 * margin_dm).relu();
    per_pair.mean(Kind::Float)
}

/// Every term of the pair loss, as scalar tensors (the total carries the gradient).
#[derive(Debug)]
pub struct LossTerms {
    /// The loss to minimise.
    pub total: Tensor,
    /// Mean reconstruction term over both images.
    pub reconstruction: Tensor,
    /// Mean KL term over both images.
    pub kl: Tensor,
    /// The relation loss L_r.
    pub relation: Tensor,
}

/// Inputs of one image side of a pair batch.
pub struct Side<'a> {
    /// The images.
    pub x: &'a Tensor,
    /// Their reconstructions.
    pub recon: &'a Tensor,
    /// Posterior means.
    pub mu: &'a Tensor,
    /// Posterior log-variances.
    pub logvar: &'a Tensor,
}

/// L(I₁, I₂) for a batch of pairs.
pub fn pair_loss(
    first: &Side<'_>,
    second: &Side<'_>,
    relation: &Tensor,
    params: &LossParams,
) -> LossTerms {
    let (r1, k1) = vae_terms(first.x, first.recon, first.mu, first.logvar);
    let (r2, k2) = vae_terms(second.x, second.recon, second.mu, second.logvar);
    let reconstruction = (r1 + r2) * 0.5;
    let kl = (k1 + k2) * 0.5;
    let relation = relation_loss(first.mu, second.mu, relation, params.margin_dm);
    let total = &reconstruction + &kl * params.beta + &relation * params.alpha;
    LossTerms {
        total,
        reconstruction,
        kl,
        relation,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use tch::nn::{self, Module, OptimizerConfig};

    fn t(values: &[f32], shape: &[i64]) -> Tensor {
        Tensor::from_slice(values).view(shape)
    }

    #[test]
    fn vae_terms_match_a_hand_computation() {
        // Two "images" of two pixels each.
        let x = t(&[0.0, 1.0, 0.5, 0.5], &[2, 2]);
        let recon = t(&[0.5, 1.0, 0.0, 0.25], &[2, 2]);
        // (0.25 + 0 + 0.25 + 0.0625) / 2
        let mu = t(&[1.0, 0.0, 0.0, 2.0], &[2, 2]);
        let logvar = t(&[0.0, 1.0, 0.0, 0.0], &[2, 2]);
        let (r, k) = vae_terms(&x, &recon, &mu, &logvar);
        assert!((r.double_value(&[]) - 0.28125).abs() < 1e-6);
        // KL per element: -0.5 (1 + lv - mu² - e^lv): 0.5, 0.5(e-2), 0, 2 → sum / 2
        let expected = (0.5 + 0.5 * (std::f64::consts::E - 2.0) + 0.0 + 2.0) / 2.0;
        assert!(
            (k.double_value(&[]) - expected).abs() < 1e-6,
            "{}",
            k.double_value(&[])
        );
    }

    #[test]
    fn relation_loss_matches_equation_3() {
        let z1 = t(&[0.0, 0.0, 0.0, 0.0, 0.0, 0.0], &[3, 2]);
        let z2 = t(&[1.0, 2.0, 1.0, 2.0, 1.0, 2.0], &[3, 2]);
        // L1 distance 3 for every pair; d_m = 4.
        let rel = Tensor::from_slice(&[
            relation_code(Relation::Inclusive),
            relation_code(Relation::Independent),
            relation_code(Relation::Exclusive),
        ]);
        let loss = relation_loss(&z1, &z2, &rel, 4.0).double_value(&[]);
        // inclusive 3, independent max(0, 4-3) = 1, exclusive max(0, 8-3) = 5 → mean 3
        assert!((loss - 3.0).abs() < 1e-6, "{loss}");
        // Beyond the margins only inclusive pairs cost anything.
        let far = t(&[10.0, 10.0, 10.0, 10.0, 10.0, 10.0], &[3, 2]);
        assert!((relation_loss(&z1, &far, &rel, 4.0).double_value(&[]) - 20.0 / 3.0).abs() < 1e-5);
    }

    #[test]
    fn alpha_zero_is_a_plain_beta_vae() {
        let x = t(&[0.2, 0.4], &[1, 2]);
        let mu = t(&[0.5, -0.5], &[1, 2]);
        let lv = t(&[0.1, -0.1], &[1, 2]);
        let side = Side {
            x: &x,
            recon: &x,
            mu: &mu,
            logvar: &lv,
        };
        let other_mu = t(&[5.0, 5.0], &[1, 2]);
        let other = Side {
            x: &x,
            recon: &x,
            mu: &other_mu,
            logvar: &lv,
        };
        let rel = Tensor::from_slice(&[relation_code(Relation::Inclusive)]);
        let p = LossParams {
            alpha: 0.0,
            beta: 2.0,
            margin_dm: 1.0,
        };
        let terms = pair_loss(&side, &other, &rel, &p);
        let expected = terms.reconstruction.double_value(&[]) + 2.0 * terms.kl.double_value(&[]);
        assert!((terms.total.double_value(&[]) - expected).abs() < 1e-6);
        // By hand: recon = x, so no reconstruction error; KL −½Σ(1 + lv − μ² − e^lv) is
        // 0.255004 for the first side and 25.005004 for the second, mean 12.630004; the
        // total is β·KL = 25.260008 with nothing of L_r in it.
        assert!(terms.reconstruction.double_value(&[]).abs() < 1e-9);
        let kl = terms.kl.double_value(&[]);
        assert!((kl - 12.630_004).abs() < 1e-4, "{kl}");
        let total = terms.total.double_value(&[]);
        assert!((total - 25.260_008).abs() < 1e-4, "{total}");
        // L_r of the inclusive pair, the L1 distance |0.5 − 5| + |−0.5 − 5| = 10.
        let relation = terms.relation.double_value(&[]);
        assert!(
            (relation - 10.0).abs() < 1e-5,
            "L_r is still reported: {relation}"
        );
    }

    /// A few optimiser steps on L_r alone pull an inclusive pair together and push an
    /// exclusive pair apart.
    #[test]
    fn relation_loss_pulls_inclusive_together_and_pushes_exclusive_apart() {
        let _rng = crate::tch_rng_lock();
        tch::manual_seed(3);
        let vs = nn::VarStore::new(tch::Device::Cpu);
        let enc = nn::seq()
            .add(nn::linear(vs.root() / "a", 4, 16, Default::default()))
            .add_fn(|x| x.tanh())
            .add(nn::linear(vs.root() / "b", 16, 8, Default::default()));
        let mut opt = nn::Adam::default().build(&vs, 1e-2).unwrap();
        let a = Tensor::randn([2, 4], (Kind::Float, tch::Device::Cpu));
        let b = Tensor::randn([2, 4], (Kind::Float, tch::Device::Cpu));
        let rel = Tensor::from_slice(&[
            relation_code(Relation::Inclusive),
            relation_code(Relation::Exclusive),
        ]);
        let dist = |za: &Tensor, zb: &Tensor| {
            (za - zb)
                .abs()
                .sum_dim_intlist(&[1i64][..], false, Kind::Float)
        };
        let before = tch::no_grad(|| dist(&enc.forward(&a), &enc.forward(&b)));
        for _ in 0..60 {
            let loss = relation_loss(&enc.forward(&a), &enc.forward(&b), &rel, 6.0);
            opt.backward_step(&loss);
        }
        let after = tch::no_grad(|| dist(&enc.forward(&a), &enc.forward(&b)));
        let (inc_before, inc_after) = (before.double_value(&[0]), after.double_value(&[0]));
        let (exc_before, exc_after) = (before.double_value(&[1]), after.double_value(&[1]));
        assert!(
            inc_after < 0.5 * inc_before,
            "inclusive {inc_before} -> {inc_after}"
        );
        assert!(
            exc_after > exc_before && exc_after > 11.0,
            "exclusive {exc_before} -> {exc_after}"
        );
    }
}
