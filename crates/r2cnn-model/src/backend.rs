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

/// The backends this build knows, in the order `--help` lists them.
pub fn available() -> Vec<&'static str> {
    let mut v = vec!["flex"];
    if cfg!(feature = "ndarray") {
        v.push("ndarray");
    }
    if cfg!(feature = "tch") {
        v.push("tch");
    }
    if cfg!(feature = "cuda") {
        v.push("cuda");
    }
    if cfg!(feature = "wgpu") {
        v.push("wgpu");
    }
    v
}

/// The device for a backend name, device index `index` where the backend has several.
pub fn device(name: &str, index: usize) -> Result<Device, String> {
    let _ = index;
    match name {
        "flex" => Ok(Device::flex()),
        #[cfg(feature = "ndarray")]
        #[allow(deprecated)]
        "ndarray" => Ok(Device::ndarray()),
        #[cfg(feature = "tch")]
        #[allow(deprecated)]
        "tch" => Ok(Device::libtorch()),
        #[cfg(feature = "cuda")]
        "cuda" => Ok(Device::cuda(index)),
        #[cfg(feature = "wgpu")]
        "wgpu" => Ok(Device::wgpu(burn::tensor::DeviceKind::DiscreteGpu(index))),
        other => Err(format!(
            "unknown or not compiled-in device `{other}`: this build has {} (enable the crate feature of the same name)",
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
        assert!(device("flex", 0).is_ok());
        let e = device("abacus", 0).unwrap_err();
        assert!(
            e.contains("unknown or not compiled-in device `abacus`") && e.contains("flex"),
            "{e}"
        );
    }
}
