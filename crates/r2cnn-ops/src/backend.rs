//! Choosing a compute device by name: `--device` and `run.device` take
//! `BACKEND[:KIND][:INDEX]` ([`DeviceSpec`], spellings in [`SPELLINGS`]).
//!
//! `flex` (pure-Rust CPU) is always compiled in and the default; the others need the crate
//! feature of the same name. A device that cannot be opened (no driver, no adapter of the
//! asked kind, an index past the last device) is an error naming what is missing, before any
//! work starts, never a panic in a worker thread.

use std::fmt;
use std::str::FromStr;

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

/// The crate features this build of the compute crate was compiled with (`x86-v4` and the optional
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

/// A compute backend, the first part of a device name. Every name parses whatever this
/// build holds; [`DeviceSpec::device`] says when a backend is not compiled in.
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

impl fmt::Display for BackendKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for BackendKind {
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

/// Which device of a backend that has several kinds: a wgpu adapter type, or libtorch's CPU
/// or CUDA device.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Adapter {
    /// The backend's default: wgpu's best adapter (a high-power GPU first; cubecl's
    /// `CUBECL_WGPU_DEFAULT_DEVICE` overrides it), libtorch's CPU, the only device of the
    /// others.
    Default,
    /// A discrete GPU (wgpu).
    Discrete,
    /// An integrated GPU (wgpu).
    Integrated,
    /// A virtual GPU (wgpu).
    Virtual,
    /// A CPU adapter (wgpu: a software Vulkan driver such as Mesa's lavapipe), or libtorch's
    /// CPU device.
    Cpu,
    /// libtorch's CUDA devices.
    Cuda,
}

impl Adapter {
    fn name(self) -> &'static str {
        match self {
            Adapter::Default => "",
            Adapter::Discrete => "discrete",
            Adapter::Integrated => "integrated",
            Adapter::Virtual => "virtual",
            Adapter::Cpu => "cpu",
            Adapter::Cuda => "cuda",
        }
    }

    /// The kinds `backend` takes after its name, and whether they take an index.
    fn of(backend: BackendKind) -> &'static [(Adapter, bool)] {
        match backend {
            BackendKind::Flex | BackendKind::Ndarray => &[],
            BackendKind::Cuda => &[],
            BackendKind::Tch => &[(Adapter::Cpu, false), (Adapter::Cuda, true)],
            BackendKind::Wgpu => &[
                (Adapter::Discrete, true),
                (Adapter::Integrated, true),
                (Adapter::Virtual, true),
                (Adapter::Cpu, false),
            ],
        }
    }
}

/// How `--device` is spelled, for `--help` and errors.
pub const SPELLINGS: &str = "flex | ndarray | cuda[:N] | wgpu[:discrete[:N]|:integrated[:N]|:virtual[:N]|:cpu] | tch[:cpu|:cuda[:N]]";

/// A compute device by name: `flex`, `ndarray`, `cuda`, `cuda:1`, `wgpu` (the best adapter),
/// `wgpu:cpu` (a software Vulkan device), `wgpu:discrete:1`, `tch`, `tch:cuda:0`… The
/// index, where a backend takes one, may instead come from `run.devices`
/// ([`DeviceSpec::indices`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct DeviceSpec {
    /// The backend.
    pub backend: BackendKind,
    /// The kind of device within the backend.
    pub adapter: Adapter,
    /// The device index the name gives, if any.
    pub index: Option<usize>,
}

impl DeviceSpec {
    /// Flex, the default.
    pub const FLEX: DeviceSpec = DeviceSpec::of(BackendKind::Flex);

    /// The backend's default device.
    pub const fn of(backend: BackendKind) -> Self {
        DeviceSpec {
            backend,
            adapter: Adapter::Default,
            index: None,
        }
    }

    /// Whether the backend computes on the host CPU (flex, ndarray, libtorch's CPU; a wgpu
    /// CPU adapter counts as a device, since its memory and kernels are wgpu's).
    pub fn is_host_cpu(&self) -> bool {
        match self.backend {
            BackendKind::Flex | BackendKind::Ndarray => true,
            BackendKind::Tch => self.adapter != Adapter::Cuda,
            BackendKind::Cuda | BackendKind::Wgpu => false,
        }
    }

    /// Whether `index` names a device of its own (GPUs) rather than the one host CPU.
    fn indexed(&self) -> bool {
        match self.backend {
            BackendKind::Cuda => true,
            BackendKind::Tch => self.adapter == Adapter::Cuda,
            BackendKind::Wgpu => self.adapter != Adapter::Cpu,
            BackendKind::Flex | BackendKind::Ndarray => false,
        }
    }

    /// The device indices to train on, given `run.devices`: the name's own index when it has
    /// one (`cuda:1`; then `run.devices` must be left at `[0]` or say the same), else
    /// `devices`.
    pub fn indices(&self, devices: &[usize]) -> Result<Vec<usize>, String> {
        match self.index {
            None => Ok(devices.to_vec()),
            Some(i) if devices == [0] || devices == [i] => Ok(vec![i]),
            Some(_) => Err(format!(
                "device `{self}` names its index and run.devices says {devices:?}: give the \
                 index once (`--device {} --devices {}`)",
                DeviceSpec {
                    index: None,
                    ..*self
                },
                devices
                    .iter()
                    .map(usize::to_string)
                    .collect::<Vec<_>>()
                    .join(",")
            )),
        }
    }

    /// This spec with device index `index` (where the backend takes one).
    pub fn at(&self, index: usize) -> DeviceSpec {
        DeviceSpec {
            index: self.indexed().then_some(index),
            ..*self
        }
    }

    /// Opens the device: index `index` where the backend has several, the name's own index
    /// when it gives one. Errors name what is missing: a backend not compiled in, no driver,
    /// no adapter of the asked kind, an index past the last device.
    pub fn device(&self, index: usize) -> Result<Device, String> {
        let spec = match self.index {
            Some(_) => *self,
            None => self.at(index),
        };
        let index = spec.index.unwrap_or(0);
        if !spec.backend.compiled_in() {
            return Err(format!(
                "device `{}` is not compiled in: this build has {} (enable the crate feature of \
                 the same name)",
                spec.backend,
                available().join(", ")
            ));
        }
        let _ = index;
        match spec.backend {
            BackendKind::Flex => Ok(Device::flex()),
            #[cfg(feature = "ndarray")]
            #[allow(deprecated)]
            BackendKind::Ndarray => Ok(Device::ndarray()),
            #[cfg(feature = "tch")]
            #[allow(deprecated)]
            BackendKind::Tch => Ok(match spec.adapter {
                Adapter::Cuda => Device::libtorch_cuda(index),
                _ => Device::libtorch(),
            }),
            #[cfg(feature = "cuda")]
            BackendKind::Cuda => {
                let count = crate::cuda_driver::device_count(crate::cuda_driver::LIBRARIES)
                    .map_err(|e| format!("device `{spec}`: {e}"))?;
                if index >= count {
                    return Err(format!(
                        "device `{spec}`: this machine has {count} CUDA device{} (indices from 0)",
                        if count == 1 { "" } else { "s" }
                    ));
                }
                Ok(Device::cuda(index))
            }
            #[cfg(feature = "wgpu")]
            BackendKind::Wgpu => wgpu::open(&spec),
            #[allow(unreachable_patterns)]
            _ => unreachable!("checked by compiled_in"),
        }
    }
}

impl fmt::Display for DeviceSpec {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.backend.name())?;
        if self.adapter != Adapter::Default {
            write!(f, ":{}", self.adapter.name())?;
        }
        if let Some(i) = self.index {
            write!(f, ":{i}")?;
        }
        Ok(())
    }
}

impl FromStr for DeviceSpec {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, String> {
        let mut parts = s.split(':');
        let backend: BackendKind = parts.next().unwrap_or_default().parse()?;
        let rest: Vec<&str> = parts.collect();
        let bad = || format!("unknown device `{s}`: expected {SPELLINGS}");
        let index = |p: &str| p.parse::<usize>().map_err(|_| bad());
        let kinds = Adapter::of(backend);
        let mut spec = DeviceSpec::of(backend);
        match rest.as_slice() {
            [] => {}
            // cuda:N
            [n] if backend == BackendKind::Cuda => spec.index = Some(index(n)?),
            [kind, more @ ..] => {
                let &(adapter, takes_index) = kinds
                    .iter()
                    .find(|(a, _)| a.name() == *kind)
                    .ok_or_else(bad)?;
                spec.adapter = adapter;
                match more {
                    [] => {}
                    [n] if takes_index => spec.index = Some(index(n)?),
                    _ => return Err(bad()),
                }
            }
        }
        Ok(spec)
    }
}

#[cfg(feature = "wgpu")]
mod wgpu {
    use std::sync::{Mutex, PoisonError};

    use burn::prelude::*;
    use burn::tensor::DeviceKind;

    use super::{Adapter, DeviceSpec};

    /// The wgpu devices opened so far: Burn registers a wgpu runtime once per adapter
    /// selector, and a second `init` of the same one is an error, so each is opened once and
    /// handed out again.
    static OPENED: Mutex<Vec<(DeviceKind, Device)>> = Mutex::new(Vec::new());

    pub(super) fn open(spec: &DeviceSpec) -> Result<Device, String> {
        let i = spec.index.unwrap_or(0);
        let kind = match spec.adapter {
            Adapter::Default if i == 0 => DeviceKind::DefaultDevice,
            Adapter::Default => {
                return Err(format!(
                    "device `{spec}`: wgpu's default adapter is one device; name the kind for \
                     several (e.g. --device wgpu:discrete --devices 0,1)"
                ));
            }
            Adapter::Discrete => DeviceKind::DiscreteGpu(i),
            Adapter::Integrated => DeviceKind::IntegratedGpu(i),
            Adapter::Virtual => DeviceKind::VirtualGpu(i),
            Adapter::Cpu | Adapter::Cuda => DeviceKind::Cpu,
        };
        let mut opened = OPENED.lock().unwrap_or_else(PoisonError::into_inner);
        if let Some((_, d)) = opened.iter().find(|(k, _)| *k == kind) {
            return Ok(d.clone());
        }
        let device = Device::wgpu_options()
            .device_kind(kind.clone())
            .init()
            .map_err(|e| {
                format!(
                    "device `{spec}`: {e} (a machine without a GPU can run wgpu on Mesa's \
                     software Vulkan driver: install mesa-vulkan-drivers and libvulkan1, then \
                     use --device wgpu:cpu)"
                )
            })?;
        opened.push((kind, device.clone()));
        Ok(device)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn flex_is_always_there_and_unknown_names_are_errors() {
        assert!(available().contains(&"flex"));
        assert!(DeviceSpec::FLEX.device(0).is_ok());
        let e = "abacus".parse::<DeviceSpec>().unwrap_err();
        assert_eq!(
            e,
            "unknown device `abacus`: expected one of flex, ndarray, tch, cuda, wgpu"
        );
        for k in BackendKind::ALL {
            assert_eq!(k.name().parse::<BackendKind>(), Ok(k));
            let spec = DeviceSpec::of(k);
            assert_eq!(k.name().parse::<DeviceSpec>(), Ok(spec));
            if !k.compiled_in() {
                let e = spec.device(0).unwrap_err();
                assert!(
                    e.starts_with(&format!(
                        "device `{k}` is not compiled in: this build has flex"
                    )),
                    "{e}"
                );
            }
        }
        assert!(DeviceSpec::of(BackendKind::Flex).device(0).is_ok());
    }

    #[test]
    fn device_names_round_trip_and_bad_ones_say_how_to_spell_them() {
        for name in [
            "flex",
            "ndarray",
            "cuda",
            "cuda:1",
            "wgpu",
            "wgpu:cpu",
            "wgpu:discrete",
            "wgpu:discrete:1",
            "wgpu:integrated:0",
            "wgpu:virtual",
            "tch",
            "tch:cpu",
            "tch:cuda",
            "tch:cuda:3",
        ] {
            let spec: DeviceSpec = name.parse().unwrap();
            assert_eq!(spec.to_string(), name);
        }
        let s: DeviceSpec = "wgpu:integrated:2".parse().unwrap();
        assert_eq!(
            (s.backend, s.adapter, s.index),
            (BackendKind::Wgpu, Adapter::Integrated, Some(2))
        );
        for bad in [
            "flex:0",
            "ndarray:cpu",
            "cuda:x",
            "cuda:0:1",
            "wgpu:cpu:1",
            "wgpu:gpu",
            "wgpu:1",
            "tch:cpu:0",
            "tch:mps",
            "cuda:",
        ] {
            let e = bad.parse::<DeviceSpec>().unwrap_err();
            assert_eq!(e, format!("unknown device `{bad}`: expected {SPELLINGS}"));
        }
    }

    #[test]
    fn indices_come_from_the_name_or_from_run_devices_not_both() {
        let cuda: DeviceSpec = "cuda".parse().unwrap();
        assert_eq!(cuda.indices(&[0, 1]), Ok(vec![0, 1]));
        let cuda1: DeviceSpec = "cuda:1".parse().unwrap();
        assert_eq!(cuda1.indices(&[0]), Ok(vec![1]));
        assert_eq!(cuda1.indices(&[1]), Ok(vec![1]));
        assert_eq!(
            cuda1.indices(&[0, 2]).unwrap_err(),
            "device `cuda:1` names its index and run.devices says [0, 2]: give the index once \
             (`--device cuda --devices 0,2`)"
        );
        // Host CPUs have one device, whatever the index.
        assert_eq!(DeviceSpec::FLEX.at(1), DeviceSpec::FLEX);
        assert_eq!(cuda.at(2).to_string(), "cuda:2");
        assert_eq!(
            "wgpu:cpu".parse::<DeviceSpec>().unwrap().at(1).to_string(),
            "wgpu:cpu"
        );
        assert_eq!(
            "wgpu:discrete"
                .parse::<DeviceSpec>()
                .unwrap()
                .at(1)
                .to_string(),
            "wgpu:discrete:1"
        );
    }
}
