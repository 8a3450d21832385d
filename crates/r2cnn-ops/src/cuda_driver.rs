//! Asking the NVIDIA driver how many CUDA devices there are, before Burn opens one: without
//! a driver, cubecl's CUDA binding panics in a worker thread ("Unable to dynamically load the
//! cuda shared library"); `--device cuda` must instead fail with one line saying what is
//! missing. Compiled into every build (it needs no CUDA to compile), so its errors are tested
//! on machines without a GPU. Besides `gemm`, the crate's only unsafe code: loading a
//! library and calling two of its C functions.
#![allow(unsafe_code)]

/// The names cudarc (the CUDA binding cubecl uses) loads the driver by, on Linux and Windows.
pub const LIBRARIES: &[&str] = &["libcuda.so.1", "libcuda.so", "nvcuda.dll"];

/// The number of CUDA devices the driver sees, loading the driver library by the first of
/// `libraries` that opens. An error says what is missing (no driver library, a driver that
/// does not start), so that `--device cuda` on a machine without one fails with one line
/// instead of the CUDA binding's panic in a worker thread.
pub fn device_count(libraries: &[&str]) -> Result<usize, String> {
    let mut tried = Vec::new();
    for &name in libraries {
        // SAFETY: loading the NVIDIA driver library runs its initialisers, which have no
        // preconditions; nothing else of ours is in the library's way.
        match unsafe { libloading::Library::new(name) } {
            Ok(lib) => return count_devices(&lib, name),
            Err(e) => tried.push(format!("{name}: {e}")),
        }
    }
    Err(format!(
        "no CUDA driver on this machine (tried {}); install the NVIDIA driver or choose another \
         --device",
        tried.join("; ")
    ))
}

fn count_devices(lib: &libloading::Library, name: &str) -> Result<usize, String> {
    type CuInit = unsafe extern "C" fn(flags: u32) -> i32;
    type CuDeviceGetCount = unsafe extern "C" fn(count: *mut i32) -> i32;
    // SAFETY: the two symbols have these C signatures in every CUDA driver API since 2.0
    // (`CUresult cuInit(unsigned int)`, `CUresult cuDeviceGetCount(int*)`); `count` outlives
    // the call.
    unsafe {
        let init: libloading::Symbol<CuInit> = lib
            .get(b"cuInit\0")
            .map_err(|e| format!("{name} has no cuInit: {e}"))?;
        let get_count: libloading::Symbol<CuDeviceGetCount> = lib
            .get(b"cuDeviceGetCount\0")
            .map_err(|e| format!("{name} has no cuDeviceGetCount: {e}"))?;
        let status = init(0);
        if status != 0 {
            return Err(format!(
                "the CUDA driver ({name}) did not start: cuInit returned error {status} (100: no \
                 CUDA device, 35: the driver is older than the runtime)"
            ));
        }
        let mut count = 0i32;
        let status = get_count(&mut count);
        if status != 0 {
            return Err(format!("cuDeviceGetCount returned error {status}"));
        }
        Ok(usize::try_from(count).unwrap_or(0))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_missing_cuda_driver_is_one_line_naming_the_libraries_tried() {
        // Library names that exist nowhere: the probe's answer on a machine without the
        // NVIDIA driver (this one), whatever the machine running the test has.
        let e = device_count(&["libr2grasp-absent-cuda.so.1", "libr2grasp-absent-cuda.so"])
            .unwrap_err();
        assert!(
            e.starts_with("no CUDA driver on this machine (tried libr2grasp-absent-cuda.so.1: "),
            "{e}"
        );
        assert!(e.contains("; libr2grasp-absent-cuda.so: "), "{e}");
        assert!(
            e.ends_with("install the NVIDIA driver or choose another --device"),
            "{e}"
        );
        assert!(!e.contains('\n'), "{e}");
        // The real names: on a machine with the driver, a device count; without, the same
        // one-line error.
        match crate::cuda_driver::device_count(crate::cuda_driver::LIBRARIES) {
            Ok(n) => println!("{n} CUDA device(s)"),
            Err(e) => assert!(
                e.starts_with("no CUDA driver") || e.contains("cuInit"),
                "{e}"
            ),
        }
    }
}
