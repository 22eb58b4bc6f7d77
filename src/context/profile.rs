//! Kernel profiles: which family of kernel designs suits an adapter.
//!
//! Software rasterisers such as Mesa's lavapipe emulate every memory access one lane at a time, so
//! they want register-blocked kernels with no workgroup memory; real GPUs want the opposite
//! (workgroup-memory tiles, cooperative reductions). The profile is chosen once per context.

use std::fmt;
use std::str::FromStr;

/// Which kernel designs to use.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum KernelProfile {
    /// CPU adapters (lavapipe, SwiftShader): big per-invocation register blocks, direct loads.
    Cpu,
    /// Real GPUs: workgroup-memory tiles and cooperative reductions.
    Gpu,
}

impl KernelProfile {
    /// The profile that suits an adapter: [`KernelProfile::Cpu`] for `DeviceType::Cpu`,
    /// [`KernelProfile::Gpu`] otherwise.
    pub fn for_adapter(info: &wgpu::AdapterInfo) -> Self {
        if info.device_type == wgpu::DeviceType::Cpu {
            KernelProfile::Cpu
        } else {
            KernelProfile::Gpu
        }
    }

    /// The profile forced by the `DCIRNET_PROFILE` environment variable (`cpu` or `gpu`), if set.
    pub fn from_env() -> Option<Result<Self, String>> {
        std::env::var("DCIRNET_PROFILE").ok().map(|v| v.parse())
    }

    /// Both profiles, for tests and benchmarks.
    pub const ALL: [KernelProfile; 2] = [KernelProfile::Cpu, KernelProfile::Gpu];

    /// The values a flag that only GPU-profile kernels have (subgroups, f16 storage) takes in
    /// this profile's variant lists: off alone, or off and on.
    pub fn gpu_flag_values(self) -> &'static [bool] {
        match self {
            KernelProfile::Cpu => &[false],
            KernelProfile::Gpu => &[false, true],
        }
    }

    /// The short name used in settings and reports.
    pub fn name(self) -> &'static str {
        match self {
            KernelProfile::Cpu => "cpu",
            KernelProfile::Gpu => "gpu",
        }
    }
}

impl fmt::Display for KernelProfile {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for KernelProfile {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s.trim().to_ascii_lowercase().as_str() {
            "cpu" => Ok(KernelProfile::Cpu),
            "gpu" => Ok(KernelProfile::Gpu),
            other => Err(format!(
                "unknown kernel profile '{other}' (expected 'cpu' or 'gpu')"
            )),
        }
    }
}
