//! The devices tasks run on.
use burn::tensor::Device;

/// The training device: burn's flex CPU backend with autodiff (or the GPU
/// backend when built with `--features gpu` and `LAGVAE_DEVICE=gpu`).
pub fn training_device() -> Device {
    #[cfg(feature = "gpu")]
    if std::env::var("LAGVAE_DEVICE").as_deref() == Ok("gpu") {
        return Device::wgpu(Default::default()).autodiff();
    }
    Device::flex().autodiff()
}

/// The evaluation device (no autodiff).
pub fn eval_device() -> Device {
    Device::flex()
}
