//! Mixed precision (`train.precision = "bf16"`): the network's forward passes in a
//! libtorch autocast region, where convolutions and matrix products run in bfloat16 and
//! the rest as libtorch's autocast policy says; weights, gradients and the optimiser
//! stay fp32, and the loss is computed in fp32 from the outputs cast back. tch 0.24
//! binds no CPU autocast, so the region is entered and left through a small C++ shim
//! (`csrc/autocast.cpp`, compiled by build.rs against the same libtorch).

// The only unsafe code of the workspace: two calls into the shim, which takes plain
// integers and a pointer to a local, and catches every C++ exception itself.
#![allow(unsafe_code)]

use std::ffi::c_int;
use std::marker::PhantomData;

use tch::Device;
use unbolt_params::Precision;

use crate::LearnError;

unsafe extern "C" {
    fn unbolt_autocast_enter(cuda: c_int, was_enabled: *mut c_int, was_dtype: *mut c_int) -> c_int;
    fn unbolt_autocast_leave(cuda: c_int, was_enabled: c_int, was_dtype: c_int) -> c_int;
}

/// An autocast region on the calling thread, left when dropped (also on a panic). Not
/// `Send`: libtorch's autocast state is the thread's, so it must end where it began.
struct Region {
    cuda: c_int,
    was_enabled: c_int,
    was_dtype: c_int,
    _thread: PhantomData<*const ()>,
}

impl Region {
    fn enter(device: Device) -> Result<Self, LearnError> {
        let cuda = c_int::from(device.is_cuda());
        let (mut was_enabled, mut was_dtype): (c_int, c_int) = (0, 0);
        // SAFETY: the shim reads an integer and writes two through pointers to live
        // locals; it returns a status instead of letting a C++ exception out.
        let status = unsafe { unbolt_autocast_enter(cuda, &mut was_enabled, &mut was_dtype) };
        if status == 0 {
            Ok(Self {
                cuda,
                was_enabled,
                was_dtype,
                _thread: PhantomData,
            })
        } else {
            Err(LearnError::Autocast { device })
        }
    }
}

impl Drop for Region {
    fn drop(&mut self) {
        // SAFETY: plain integers in; the shim catches its exceptions. A failure to leave
        // cannot be reported from a drop, and libtorch has never been seen to refuse.
        let _ = unsafe { unbolt_autocast_leave(self.cuda, self.was_enabled, self.was_dtype) };
    }
}

/// Whether this CPU has bfloat16 dot-product units (AVX512-BF16; every CPU with AMX has
/// them too), where bf16 autocast is faster than fp32. On CPUs without them libtorch
/// emulates bf16 and a training epoch runs about ten times slower.
pub fn cpu_has_bf16() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::arch::is_x86_feature_detected!("avx512bf16")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// The precision `precision` stands for on `device`: auto is bf16 on a CUDA device or a
/// CPU with bfloat16 units, fp32 elsewhere; fp32 and bf16 are themselves.
pub fn resolve_precision(precision: Precision, device: Device) -> Precision {
    match precision {
        Precision::Auto if device.is_cuda() || cpu_has_bf16() => Precision::Bf16,
        Precision::Auto => Precision::Fp32,
        p => p,
    }
}

/// Runs `f` at `precision` on `device`: fp32 plainly, bf16 in an autocast region (auto as
/// [`resolve_precision`] says).
pub fn at_precision<T>(
    precision: Precision,
    device: Device,
    f: impl FnOnce() -> T,
) -> Result<T, LearnError> {
    match resolve_precision(precision, device) {
        Precision::Fp32 | Precision::Auto => Ok(f()),
        Precision::Bf16 => {
            let _region = Region::enter(device)?;
            Ok(f())
        }
    }
}

#[cfg(test)]
mod tests {
    use tch::{Kind, Tensor};

    use super::*;

    #[test]
    fn a_bf16_region_runs_matrix_products_in_bf16_and_ends_with_the_region() {
        let a = Tensor::ones([4, 4], (Kind::Float, Device::Cpu));
        let inside = at_precision(Precision::Bf16, Device::Cpu, || a.matmul(&a)).unwrap();
        assert_eq!(inside.kind(), Kind::BFloat16);
        // Elementwise ops keep their input's type under the policy.
        let add = at_precision(Precision::Bf16, Device::Cpu, || &a + 1.0).unwrap();
        assert_eq!(add.kind(), Kind::Float);
        assert_eq!(a.matmul(&a).kind(), Kind::Float, "the region did not end");
        let plain = at_precision(Precision::Fp32, Device::Cpu, || a.matmul(&a)).unwrap();
        assert_eq!(plain.kind(), Kind::Float);
    }

    #[test]
    fn regions_nest_and_a_panic_inside_leaves_the_region() {
        let a = Tensor::ones([2, 2], (Kind::Float, Device::Cpu));
        let nested = at_precision(Precision::Bf16, Device::Cpu, || {
            at_precision(Precision::Bf16, Device::Cpu, || ()).unwrap();
            a.matmul(&a)
        })
        .unwrap();
        assert_eq!(
            nested.kind(),
            Kind::BFloat16,
            "leaving the inner region ended the outer"
        );
        let caught = std::panic::catch_unwind(|| {
            at_precision(Precision::Bf16, Device::Cpu, || panic!("inside")).unwrap()
        });
        assert!(caught.is_err());
        assert_eq!(a.matmul(&a).kind(), Kind::Float);
    }
}
