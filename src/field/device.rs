//! The compute device of the networks: burn's pure-Rust NdArray CPU backend with autodiff. burn
//! 0.22 deprecates NdArray in favour of Flex; swapping backends is a change to this one function.

use burn::tensor::{Device, FloatDType, Tensor};

/// The autodiff CPU device with `dtype` as its float type. The float type is a process-wide
/// setting of the device: asking for a different one after tensors exist is an error.
#[allow(deprecated)]
pub fn cpu_device(dtype: FloatDType) -> Result<Device, String> {
    let mut device = Device::ndarray();
    if device.configure(dtype).is_err() {
        // Already configured (by an earlier call or a tensor): fine if it is the same type.
        let probe = Tensor::<1>::zeros([1], &device);
        if probe.dtype() != dtype.into() {
            return Err(format!(
                "the CPU device already computes in {:?}, not {dtype:?}",
                probe.dtype()
            ));
        }
    }
    Ok(device.autodiff())
}
