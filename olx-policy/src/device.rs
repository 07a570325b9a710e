//! Which device training and inference run on: `"cpu"` (the default) or `"cuda:<N>"` (the
//! `cuda` feature, which needs the CUDA toolkit to build).
//!
//! ```
//! use olx_policy::device::parse_device;
//!
//! assert!(parse_device("cpu")?.is_cpu());
//! let e = parse_device("gpu").unwrap_err();
//! assert!(e.to_string().contains("cuda:<N>"));
//! # Ok::<(), olx_policy::device::DeviceError>(())
//! ```

use candle_core::Device;

/// Why a device could not be had.
#[derive(Debug, thiserror::Error)]
pub enum DeviceError {
    /// The name is neither `cpu` nor `cuda:<N>`.
    #[error("unknown device {0:?}: use \"cpu\" or \"cuda:<N>\" (e.g. \"cuda:0\")")]
    Unknown(String),
    /// A CUDA device was asked of a build without the `cuda` feature.
    #[error(
        "device {0:?} needs olx built with the `cuda` feature (`--features cuda`, which needs \
         the CUDA toolkit); this build runs on the CPU only"
    )]
    NoCuda(String),
    /// The CUDA device could not be opened (no such ordinal, driver error).
    #[error("cannot open {device:?}: {source}")]
    Open {
        /// The device asked for.
        device: String,
        /// candle's error.
        source: candle_core::Error,
    },
}

/// Whether this build has candle's CUDA backend (the `cuda` feature).
pub const CUDA_ENABLED: bool = cfg!(feature = "cuda");

/// The device named `spec`: `"cpu"`, or `"cuda:<N>"` / `"cuda"` (ordinal 0). Errors with
/// [`DeviceError::Unknown`] for another name, [`DeviceError::NoCuda`] for a CUDA device in a
/// build without the `cuda` feature, and [`DeviceError::Open`] when CUDA cannot open it.
pub fn parse_device(spec: &str) -> Result<Device, DeviceError> {
    let s = spec.trim();
    if s.eq_ignore_ascii_case("cpu") {
        return Ok(Device::Cpu);
    }
    let ordinal = match s.strip_prefix("cuda") {
        Some("") => 0,
        Some(rest) => rest
            .strip_prefix(':')
            .and_then(|n| n.parse::<usize>().ok())
            .ok_or_else(|| DeviceError::Unknown(spec.to_string()))?,
        None => return Err(DeviceError::Unknown(spec.to_string())),
    };
    if !CUDA_ENABLED {
        return Err(DeviceError::NoCuda(spec.to_string()));
    }
    Device::new_cuda(ordinal).map_err(|source| DeviceError::Open {
        device: spec.to_string(),
        source,
    })
}

/// Fixes the thread count candle's CPU matrix products ask for, once, and returns it.
///
/// candle 0.11.1 asks `candle_core::utils::get_num_threads` at every CPU matmul, and without
/// `RAYON_NUM_THREADS` in the environment that call counts the physical cores by reading and
/// parsing `/proc/cpuinfo` (`num_cpus::get_physical`): about a tenth of a Push-T sweep's time
/// here, and more than half of a small network's batch-1 DDIM time (`BENCHMARKS.md`). This sets
/// `RAYON_NUM_THREADS` to the count candle would have found, so products run exactly as before
/// without the file read. rayon's global pool then has that many threads too; a
/// `RAYON_NUM_THREADS` already set is kept.
///
/// Call it first thing in `main`, before any other thread exists (it writes the process
/// environment, which other threads may be reading). The `olx` binary and the examples do, through
/// `olx::cli::init_threads`.
pub fn pin_cpu_matmul_threads() -> usize {
    if let Some(n) = std::env::var("RAYON_NUM_THREADS")
        .ok()
        .and_then(|s| s.parse::<usize>().ok())
        .filter(|&n| n > 0)
    {
        return n;
    }
    let n = candle_core::utils::get_num_threads();
    std::env::set_var("RAYON_NUM_THREADS", n.to_string());
    n
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_parse_and_bad_ones_say_what_is_accepted() {
        assert!(parse_device("cpu").unwrap().is_cpu());
        assert!(parse_device(" CPU ").unwrap().is_cpu());
        for bad in ["gpu", "cuda:", "cuda:x", "cuda0", "metal"] {
            let e = parse_device(bad).unwrap_err();
            assert!(matches!(e, DeviceError::Unknown(_)), "{bad}: {e}");
        }
    }

    #[cfg(not(feature = "cuda"))]
    #[test]
    fn cuda_without_the_feature_names_the_feature() {
        for spec in ["cuda", "cuda:0", "cuda:3"] {
            let e = parse_device(spec).unwrap_err();
            assert!(matches!(e, DeviceError::NoCuda(_)), "{spec}: {e}");
            assert!(e.to_string().contains("--features cuda"), "{e}");
        }
    }
}
