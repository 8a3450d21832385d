//! Choosing a compute device by name (`--device flex|ndarray|tch|cuda|wgpu`).
//!
//! `flex` (pure-Rust CPU) is always compiled in and the default; the others need the crate
//! feature of the same name.

use burn::prelude::*;

/// The worker threads the CPU backends use: `RAYON_NUM_THREADS` when set to a positive
/// number, else one per available core.
pub fn threads() -> usize {
    std::env::var("RAYON_NUM_THREADS")
        .ok()
        .and_then(|v| v.parse().ok())
        .filter(|&n| n > 0)
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()))
}

/// The crate features this build of the model was compiled with (`x86-v4` and the optional
/// backends), for benchmark reports.
pub fn features() -> Vec<&'static str> {
    [
        (cfg!(feature = "x86-v4"), "x86-v4"),
        (cfg!(feature = "ndarray"), "ndarray"),
        (cfg!(feature = "tch"), "tch"),
        (cfg!(feature = "cuda"), "cuda"),
        (cfg!(feature = "wgpu"), "wgpu"),
    ]
    .into_iter()
    .filter_map(|(on, name)| on.then_some(name))
    .collect()
}

/// A compute backend, by the name `--device` and `run.device` take. Every name parses
/// whatever this build holds; [`device`] says when a backend is not compiled in.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum BackendKind {
    /// Burn's pure-Rust CPU backend, always compiled in (the default).
    Flex,
    /// Burn's ndarray CPU backend (feature `ndarray`).
    Ndarray,
    /// libtorch through tch (feature `tch`).
    Tch,
    /// CUDA through cubecl (feature `cuda`).
    Cuda,
    /// wgpu (Vulkan, Metal, DX12) through cubecl (feature `wgpu`).
    Wgpu,
}

impl BackendKind {
    /// Every backend, in the order `--help` lists them.
    pub const ALL: [BackendKind; 5] = [
        BackendKind::Flex,
        BackendKind::Ndarray,
        BackendKind::Tch,
        BackendKind::Cuda,
        BackendKind::Wgpu,
    ];

    /// The name (`flex`, `ndarray`, `tch`, `cuda`, `wgpu`), also the crate feature's.
    pub fn name(self) -> &'static str {
        match self {
            BackendKind::Flex => "flex",
            BackendKind::Ndarray => "ndarray",
            BackendKind::Tch => "tch",
            BackendKind::Cuda => "cuda",
            BackendKind::Wgpu => "wgpu",
        }
    }

    /// Whether this build has the backend.
    pub fn compiled_in(self) -> bool {
        match self {
            BackendKind::Flex => true,
            BackendKind::Ndarray => cfg!(feature = "ndarray"),
            BackendKind::Tch => cfg!(feature = "tch"),
            BackendKind::Cuda => cfg!(feature = "cuda"),
            BackendKind::Wgpu => cfg!(feature = "wgpu"),
        }
    }
}

impl std::fmt::Display for BackendKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for BackendKind {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, String> {
        Self::ALL
            .into_iter()
            .find(|k| k.name() == s)
            .ok_or_else(|| {
                let names: Vec<&str> = Self::ALL.iter().map(|k| k.name()).collect();
                format!("unknown device `{s}`: expected one of {}", names.join(", "))
            })
    }
}

/// The backends this build has, in the order `--help` lists them.
pub fn available() -> Vec<&'static str> {
    BackendKind::ALL
        .into_iter()
        .filter(|k| k.compiled_in())
        .map(BackendKind::name)
        .collect()
}

/// The device of backend `kind`, device index `index` where the backend has several.
pub fn device(kind: BackendKind, index: usize) -> Result<Device, String> {
    let _ = index;
    match kind {
        BackendKind::Flex => Ok(Device::flex()),
        #[cfg(feature = "ndarray")]
        #[allow(deprecated)]
        BackendKind::Ndarray => Ok(Device::ndarray()),
        #[cfg(feature = "tch")]
        #[allow(deprecated)]
        BackendKind::Tch => Ok(Device::libtorch()),
        #[cfg(feature = "cuda")]
        BackendKind::Cuda => Ok(Device::cuda(index)),
        #[cfg(feature = "wgpu")]
        BackendKind::Wgpu => Ok(Device::wgpu(burn::tensor::DeviceKind::DiscreteGpu(index))),
        #[allow(unreachable_patterns)]
        other => Err(format!(
            "device `{other}` is not compiled in: this build has {} (enable the crate feature of the same name)",
            available().join(", ")
        )),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn flex_is_always_there_and_unknown_names_are_errors() {
        assert!(available().contains(&"flex"));
        assert!(device(BackendKind::Flex, 0).is_ok());
        let e = "abacus".parse::<BackendKind>().unwrap_err();
        assert_eq!(
            e,
            "unknown device `abacus`: expected one of flex, ndarray, tch, cuda, wgpu"
        );
        for k in BackendKind::ALL {
            assert_eq!(k.name().parse::<BackendKind>(), Ok(k));
            assert_eq!(device(k, 0).is_ok(), k.compiled_in(), "{k}");
        }
        if !BackendKind::Cuda.compiled_in() {
            let e = device(BackendKind::Cuda, 0).unwrap_err();
            assert!(
                e.starts_with("device `cuda` is not compiled in: this build has flex"),
                "{e}"
            );
        }
    }
}
