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
