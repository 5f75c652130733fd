//! The compute device of the networks: one of burn's pure-Rust CPU backends with autodiff —
//! Flex (the default: gemm matrix products and reductions on rayon; its element-wise kernels
//! are serial loops in burn-flex 0.22.1, and in a profile of a training step they run on the
//! main thread alone, ~12–15% of the samples, while the workers wait; once ~20% faster training
//! steps here, the same as NdArray in a side-by-side `idr bench step` of DTU scan 65 at
//! downscale 2, cpu.toml, Dec 2026: 0.217–0.231 against 0.231 s/step) or NdArray (the user's named crate, deprecated upstream in favour of
//! Flex), chosen by the environment variable `IDR_BACKEND`. Swapping backends is a change to
//! this file.

use burn::tensor::{Device, FloatDType, Tensor};

/// burn's CPU backends.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum CpuBackend {
    NdArray,
    Flex,
}

impl CpuBackend {
    /// The backend `IDR_BACKEND` names; Flex when it is unset.
    pub fn from_env() -> Result<Self, String> {
        CpuBackend::parse(&std::env::var("IDR_BACKEND").unwrap_or_default())
    }

    /// `flex` (or empty) or `ndarray`.
    pub fn parse(name: &str) -> Result<Self, String> {
        match name {
            "" | "flex" => Ok(CpuBackend::Flex),
            "ndarray" => Ok(CpuBackend::NdArray),
            other => Err(format!("IDR_BACKEND={other}: expected flex or ndarray")),
        }
    }
}

/// The autodiff CPU device with `dtype` as its float type, on the backend `IDR_BACKEND` names.
pub fn cpu_device(dtype: FloatDType) -> Result<Device, String> {
    cpu_device_on(CpuBackend::from_env()?, dtype)
}

/// The autodiff CPU device of `backend` with `dtype` as its float type. The float type is a
/// process-wide setting of each backend's device: asking for a different one after tensors exist
/// is an error.
#[allow(deprecated)]
pub fn cpu_device_on(backend: CpuBackend, dtype: FloatDType) -> Result<Device, String> {
    let mut device = match backend {
        CpuBackend::NdArray => Device::ndarray(),
        CpuBackend::Flex => Device::flex(),
    };
    if device.configure(dtype).is_err() {
        // Already configured (by an earlier call or a tensor): fine if it is the same type.
        let probe = Tensor::<1>::zeros([1], &device);
        if probe.dtype() != dtype.into() {
            return Err(format!(
                "the {backend:?} device already computes in {:?}, not {dtype:?}",
                probe.dtype()
            ));
        }
    }
    Ok(device.autodiff())
}
