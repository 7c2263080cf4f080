//! The devices tasks run on: burn's flex backend on the CPU, or its wgpu
//! backend (Vulkan, Metal, DX12) on a GPU when built with `--features gpu`.
use crate::error::{Error, Result};
use burn::tensor::Device;
use std::fmt;
use std::str::FromStr;

/// Where a task computes (`--device`, `train.device`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum DeviceChoice {
    /// burn's flex backend with lagvae's fused CPU kernels.
    #[default]
    Cpu,
    /// burn's wgpu backend on the machine's best adapter.
    Gpu,
}

impl DeviceChoice {
    /// The device for training (with autodiff).
    pub fn training(self) -> Result<Device> {
        Ok(self.plain()?.autodiff())
    }

    /// The device for evaluation, prediction and control (no autodiff).
    pub fn plain(self) -> Result<Device> {
        match self {
            DeviceChoice::Cpu => Ok(Device::flex()),
            DeviceChoice::Gpu => gpu::device(),
        }
    }

    /// A one-line description of the device, for logs: `cpu (flex)` or the
    /// GPU adapter's name, type and graphics API.
    pub fn describe(self) -> Result<String> {
        match self {
            DeviceChoice::Cpu => Ok("cpu (burn flex)".into()),
            DeviceChoice::Gpu => gpu::describe(),
        }
    }
}

impl fmt::Display for DeviceChoice {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            DeviceChoice::Cpu => "cpu",
            DeviceChoice::Gpu => "gpu",
        })
    }
}

impl FromStr for DeviceChoice {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        match s {
            "cpu" => Ok(DeviceChoice::Cpu),
            "gpu" => Ok(DeviceChoice::Gpu),
            _ => Err(Error::invalid(
                "--device",
                format!("'{s}' is not a device (cpu or gpu)"),
            )),
        }
    }
}

/// The training device on the CPU (flex with autodiff).
pub fn training_device() -> Device {
    Device::flex().autodiff()
}

/// The evaluation device on the CPU (flex, no autodiff).
pub fn eval_device() -> Device {
    Device::flex()
}

#[cfg(feature = "gpu")]
mod gpu {
    use super::*;
    use std::sync::OnceLock;

    /// The wgpu runtime, set up once per process: its device, or why there is none.
    fn runtime() -> &'static std::result::Result<(Device, String), String> {
        static RUNTIME: OnceLock<std::result::Result<(Device, String), String>> = OnceLock::new();
        RUNTIME.get_or_init(|| {
            let (device, setup) = Device::wgpu_options()
                .init_with_setup()
                .map_err(|e| e.to_string())?;
            let info = setup.adapter.get_info();
            let about = format!(
                "gpu: {} ({:?}, {:?}, driver {} {})",
                info.name, info.device_type, info.backend, info.driver, info.driver_info
            );
            Ok((device, about))
        })
    }

    fn unavailable(why: &str) -> Error {
        Error::invalid(
            "--device",
            format!(
                "gpu: no usable wgpu adapter ({why}); install the GPU's Vulkan driver, or Mesa's lavapipe (mesa-vulkan-drivers) to run on the CPU through Vulkan"
            ),
        )
    }

    pub(super) fn device() -> Result<Device> {
        match runtime() {
            Ok((d, _)) => Ok(d.clone()),
            Err(why) => Err(unavailable(why)),
        }
    }

    pub(super) fn describe() -> Result<String> {
        match runtime() {
            Ok((_, about)) => Ok(about.clone()),
            Err(why) => Err(unavailable(why)),
        }
    }
}

#[cfg(not(feature = "gpu"))]
mod gpu {
    use super::*;

    fn missing() -> Error {
        Error::invalid(
            "--device",
            "gpu: this lagvae was built without the `gpu` feature (build it with `cargo build --release --features gpu`)",
        )
    }

    pub(super) fn device() -> Result<Device> {
        Err(missing())
    }

    pub(super) fn describe() -> Result<String> {
        Err(missing())
    }
}
