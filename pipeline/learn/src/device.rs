//! Choosing the libtorch device a stage runs on.

pub use unbolt_params::DeviceChoice;

use crate::LearnError;

/// The device `choice` resolves to on this machine.
pub fn select_device(choice: DeviceChoice) -> Result<tch::Device, LearnError> {
    match choice {
        DeviceChoice::Cpu => Ok(tch::Device::Cpu),
        DeviceChoice::Auto => Ok(tch::Device::cuda_if_available()),
        DeviceChoice::Cuda if tch::Cuda::is_available() => Ok(tch::Device::Cuda(0)),
        DeviceChoice::Cuda => Err(LearnError::NoCuda),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use tch::{Kind, Tensor, nn, nn::Module, nn::OptimizerConfig};

    /// A small conv + linear network: one forward and backward pass and an Adam step
    /// change the weights and lower the loss on a fixed batch.
    fn forward_backward(device: tch::Device) {
        let _rng = crate::tch_rng_lock();
        tch::manual_seed(7);
        let vs = nn::VarStore::new(device);
        let root = vs.root();
        let net = nn::seq()
            .add(nn::conv2d(
                &root / "conv",
                3,
                4,
                3,
                nn::ConvConfig {
                    padding: 1,
                    ..Default::default()
                },
            ))
            .add_fn(|x| x.relu().adaptive_avg_pool2d([1, 1]).flatten(1, -1))
            .add(nn::linear(&root / "fc", 4, 2, Default::default()));
        let mut opt = nn::Adam::default().build(&vs, 1e-2).unwrap();
        let x = Tensor::randn([8, 3, 16, 16], (Kind::Float, device));
        let y = Tensor::randn([8, 2], (Kind::Float, device));
        let first = net.forward(&x).mse_loss(&y, tch::Reduction::Mean);
        let first_value = first.double_value(&[]);
        opt.backward_step(&first);
        let mut last_value = first_value;
        for _ in 0..20 {
            let loss = net.forward(&x).mse_loss(&y, tch::Reduction::Mean);
            last_value = loss.double_value(&[]);
            opt.backward_step(&loss);
        }
        assert!(first_value.is_finite() && last_value.is_finite());
        assert!(
            last_value < first_value,
            "loss did not fall: {first_value} -> {last_value}"
        );
    }

    #[test]
    fn tch_trains_a_small_network_on_cpu() {
        forward_backward(tch::Device::Cpu);
    }

    #[test]
    fn tch_trains_a_small_network_on_cuda_when_there_is_one() {
        if !tch::Cuda::is_available() {
            eprintln!(
                "no CUDA device here: the CUDA half of the smoke test checks only that CPU fallback is chosen"
            );
            assert_eq!(select_device(DeviceChoice::Auto).unwrap(), tch::Device::Cpu);
            assert!(matches!(
                select_device(DeviceChoice::Cuda),
                Err(LearnError::NoCuda)
            ));
            return;
        }
        forward_backward(tch::Device::Cuda(0));
    }
}
