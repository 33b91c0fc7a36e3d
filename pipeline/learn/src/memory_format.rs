//! Where training's tensors lie in memory (`train.memory_format`): channels-last keeps
//! the NCHW shapes and gives the images and the convolution weights NHWC strides, which
//! makes libtorch's oneDNN convolutions take their NHWC kernels; every op after a
//! channels-last convolution keeps the layout. tch binds no memory format, so the strides
//! are made by a permutation: NCHW → NHWC, made contiguous, and viewed back as NCHW.

use tch::{Device, Tensor, nn};
use unbolt_params::MemoryFormat;

use crate::LearnError;

/// Whether this CPU has AVX-512 without AMX: the CPUs where channels-last was measured
/// faster for the training step (docs/experiments/2026-12-25-channels-last.md). With
/// AMX it was measured slower; AVX2-only CPUs were not measured. (`train.memory_format
/// = "auto"` follows it; the default is contiguous, for the states it learns.)
pub fn cpu_prefers_channels_last() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        // AMX-TILE is CPUID leaf 7's EDX bit 24 (std's detection of it is not stable yet).
        let amx = std::arch::x86_64::__cpuid_count(7, 0).edx & (1 << 24) != 0;
        std::arch::is_x86_feature_detected!("avx512f") && !amx
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// The format `format` stands for on `device`: auto is channels-last on a CPU that
/// [`cpu_prefers_channels_last`], contiguous on any other CPU and on CUDA.
pub fn resolve_memory_format(format: MemoryFormat, device: Device) -> MemoryFormat {
    match format {
        MemoryFormat::Auto if !device.is_cuda() && cpu_prefers_channels_last() => {
            MemoryFormat::ChannelsLast
        }
        MemoryFormat::Auto => MemoryFormat::Contiguous,
        f => f,
    }
}

/// `x` (N×C×H×W) with channels-last strides, the same values; other ranks unchanged.
pub(crate) fn channels_last(x: &Tensor) -> Tensor {
    if x.dim() == 4 {
        x.permute([0, 2, 3, 1]).contiguous().permute([0, 3, 1, 2])
    } else {
        x.shallow_clone()
    }
}

/// `x` laid out as `format` (resolved): channels-last strides, or `x` itself.
pub fn laid_out(x: &Tensor, format: MemoryFormat) -> Tensor {
    match format {
        MemoryFormat::ChannelsLast => channels_last(x),
        MemoryFormat::Contiguous | MemoryFormat::Auto => x.shallow_clone(),
    }
}

/// Gives every 4-D variable of `vs` (the convolution weights) channels-last strides in
/// place: the same values, the same variables (an optimiser built on them keeps them).
pub fn vars_channels_last(vs: &nn::VarStore) -> Result<(), LearnError> {
    tch::no_grad(|| {
        for (_, mut v) in vs.variables() {
            if v.dim() == 4 {
                let nhwc = channels_last(&v);
                v.f_set_data(&nhwc)
                    .map_err(LearnError::torch("laying the weights out channels-last"))?;
            }
        }
        Ok(())
    })
}

/// The variables of `vs` by name, each contiguous (a no-op for contiguous ones), for
/// writing: safetensors holds row-major data, and tch refuses other strides.
pub(crate) fn contiguous_variables(vs: &nn::VarStore) -> Vec<(String, Tensor)> {
    vs.variables()
        .into_iter()
        .map(|(name, t)| (name, t.contiguous()))
        .collect()
}

#[cfg(test)]
mod tests {
    use tch::Kind;

    use super::*;

    #[test]
    fn channels_last_keeps_shape_and_values_and_changes_the_strides() {
        let x = Tensor::arange(2 * 3 * 4 * 5, (Kind::Float, Device::Cpu)).view([2, 3, 4, 5]);
        let y = channels_last(&x);
        assert_eq!(y.size(), x.size());
        assert!(y.equal(&x));
        assert_eq!(y.stride(), [60, 1, 15, 3], "not NHWC strides");
        assert!(!y.is_contiguous());
        assert!(y.contiguous().is_contiguous());
        let v = Tensor::ones([3, 4], (Kind::Float, Device::Cpu));
        assert_eq!(channels_last(&v).stride(), v.stride());
    }

    #[test]
    fn auto_is_contiguous_on_cuda_and_what_the_cpu_prefers_on_the_cpu() {
        let cpu = resolve_memory_format(MemoryFormat::Auto, Device::Cpu);
        let expected = if cpu_prefers_channels_last() {
            MemoryFormat::ChannelsLast
        } else {
            MemoryFormat::Contiguous
        };
        assert_eq!(cpu, expected);
        assert_eq!(
            resolve_memory_format(MemoryFormat::Auto, Device::Cuda(0)),
            MemoryFormat::Contiguous
        );
        for f in [MemoryFormat::Contiguous, MemoryFormat::ChannelsLast] {
            assert_eq!(resolve_memory_format(f, Device::Cpu), f);
        }
        // /proc/cpuinfo says the same as CPUID, where there is one.
        if let Ok(info) = std::fs::read_to_string("/proc/cpuinfo")
            && let Some(flags) = info.lines().find(|l| l.starts_with("flags"))
        {
            let has = |f: &str| flags.split_whitespace().any(|x| x == f);
            assert_eq!(
                cpu_prefers_channels_last(),
                has("avx512f") && !has("amx_tile")
            );
        }
    }

    #[test]
    fn a_training_step_channels_last_is_the_contiguous_step_up_to_rounding() {
        use crate::loss::LossParams;
        use crate::model::{Vae, pair_pass};
        use unbolt_params::{ArchParams, Precision, Preset};
        let _rng = crate::tch_rng_lock();
        // Losses and the gradient of every weight after one step from the same weights and
        // batch, in each layout (train mode: batch statistics; the latent sample drawn from
        // the same seed).
        let step = |format: MemoryFormat| {
            tch::manual_seed(3);
            let vs = nn::VarStore::new(Device::Cpu);
            let vae = Vae::new(&vs.root(), &ArchParams::preset(Preset::Small)).unwrap();
            let x1 = Tensor::rand([4, 3, 64, 64], (Kind::Float, Device::Cpu));
            let x2 = Tensor::rand([4, 3, 64, 64], (Kind::Float, Device::Cpu));
            let rel = Tensor::from_slice(&[0i64, 1, 2, 0]);
            if format == MemoryFormat::ChannelsLast {
                vars_channels_last(&vs).unwrap();
            }
            let (x1, x2) = (laid_out(&x1, format), laid_out(&x2, format));
            let loss = LossParams::default();
            let (t, o1, _) = pair_pass(&vae, &x1, &x2, &rel, &loss, true, Precision::Fp32).unwrap();
            t.total.backward();
            let mut grads: Vec<(String, Tensor)> = vs
                .variables()
                .into_iter()
                .map(|(name, v)| (name, v.grad().contiguous()))
                .collect();
            grads.sort_by(|a, b| a.0.cmp(&b.0));
            (t.total.double_value(&[]), o1.recon.contiguous(), grads)
        };
        let (loss_a, recon_a, grads_a) = step(MemoryFormat::Contiguous);
        let (loss_b, recon_b, grads_b) = step(MemoryFormat::ChannelsLast);
        assert!(
            (loss_a - loss_b).abs() <= 1e-4 * loss_a.abs(),
            "{loss_a} {loss_b}"
        );
        let max_diff = |a: &Tensor, b: &Tensor| (a - b).abs().max().double_value(&[]);
        assert!(max_diff(&recon_a, &recon_b) < 1e-4);
        // The gradients agree as a whole, not weight by weight: batch norm over a small
        // batch turns other summation orders into differences of up to ~15 % in single
        // small gradients (PyTorch's channels_last gives the same: 1.7 % over all weights
        // on this network). A layout that got the arithmetic wrong differs by order one.
        assert_eq!(grads_a.len(), grads_b.len());
        let flat = |g: &[(String, Tensor)]| {
            Tensor::cat(
                &g.iter().map(|(_, t)| t.flatten(0, -1)).collect::<Vec<_>>(),
                0,
            )
        };
        let (a, b) = (flat(&grads_a), flat(&grads_b));
        let relative = (&a - &b).norm().double_value(&[]) / a.norm().double_value(&[]);
        assert!(relative < 0.05, "gradients {relative} apart");
    }

    #[test]
    fn weights_laid_out_channels_last_are_written_contiguous_with_their_values() {
        let _rng = crate::tch_rng_lock();
        let vs = nn::VarStore::new(Device::Cpu);
        let w = vs.root().randn("w", &[4, 3, 3, 3], 0.0, 1.0);
        let b = vs.root().randn("b", &[4], 0.0, 1.0);
        let before = w.copy();
        vars_channels_last(&vs).unwrap();
        let w_now = &vs.variables()["w"];
        assert!(!w_now.is_contiguous(), "the weight kept its strides");
        assert!(w_now.equal(&before));
        assert!(w.equal(&before), "the variable was replaced, not re-laid");
        assert!(w_now.requires_grad());
        let written = contiguous_variables(&vs);
        assert_eq!(written.len(), 2);
        for (name, t) in &written {
            assert!(t.is_contiguous(), "{name}");
        }
        let by_name: std::collections::HashMap<_, _> = written.into_iter().collect();
        assert!(by_name["w"].equal(&before));
        assert!(by_name["b"].equal(&b));
    }
}
