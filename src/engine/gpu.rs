//! wgpu backend (placeholder: being written).

/// One compute adapter found on this machine.
#[derive(Debug, Clone, serde::Serialize)]
pub struct DeviceInfo {
    pub name: String,
    /// "DiscreteGpu", "IntegratedGpu", "Cpu" (software, e.g. lavapipe), ...
    pub device_type: String,
    pub backend: String,
    pub driver: String,
    /// True for real hardware (not a software rasteriser).
    pub hardware: bool,
}

/// Lists the compute adapters wgpu can see.
pub fn list_devices() -> crate::Result<Vec<DeviceInfo>> {
    Ok(Vec::new())
}
