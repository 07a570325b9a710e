//! Import of a diffusion_policy replay buffer (a Zarr v2 group with `data/<key>` arrays
//! concatenated over episodes and `meta/episode_ends`, as diffusion_policy's `ReplayBuffer`
//! writes it) into an olx [`EpisodeStore`].
//!
//! An olx store already has that layout, so diffusion_policy reads olx demos as they are; the
//! import goes the other way, for data recorded with diffusion_policy's tools (its Push-T
//! replay, teleoperation recorded with its scripts). A replay buffer says nothing of roles, so
//! [`ReplayImport`] names them: the action key, and either explicit observation keys or, by
//! default, every other float array as a low-dim observation and every `(H, W, 3)` byte array
//! as an image. Float64 and integer arrays are converted to `f32`. Each episode becomes one
//! committed episode of the new store (atomic, as every store write), with metadata that
//! records where it came from; diffusion_policy keeps no per-episode seed, so the seed is the
//! episode's index.
//!
//! ```no_run
//! use olx_core::dataset::{import_replay_buffer, ReplayImport};
//!
//! let r = import_replay_buffer(
//!     "pusht_cchi_v7_replay.zarr".as_ref(),
//!     "demos/pusht_dp.zarr".as_ref(),
//!     &ReplayImport::default(),
//! )?;
//! println!("{} episodes, {} steps; skipped {:?}", r.episodes, r.steps, r.skipped);
//! # Ok::<(), olx_core::dataset::DatasetError>(())
//! ```

use std::collections::BTreeMap;
use std::path::Path;

use ndarray::{ArrayD, IxDyn};
use serde::{Deserialize, Serialize};
use zarrs::array::Array;

use super::episode::{ArrayData, Episode, EpisodeMeta};
use super::error::{DatasetError, Result};
use super::schema::{KeyKind, KeySpec, Schema};
use super::store::{open_storage, read_zarray, rows_subset, EpisodeStore, ZArray, EPISODE_ENDS};

/// Which arrays of a replay buffer become which keys (a TOML/JSON table; every field has a
/// default).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ReplayImport {
    /// The action array under `data/` (default `"action"`).
    pub action: String,
    /// Arrays imported as low-dim observations; default `None`: every float array other than
    /// the action and the conditions.
    pub low_dim: Option<Vec<String>>,
    /// Arrays imported as images (`u8`, `(H, W, 3)` per step); default `None`: every such
    /// array.
    pub images: Option<Vec<String>>,
    /// Arrays imported as per-step conditioning labels (default none).
    pub conditions: Vec<String>,
    /// The expert name recorded in each episode's metadata (default
    /// `"diffusion_policy_replay"`).
    pub expert: String,
}

impl Default for ReplayImport {
    fn default() -> Self {
        Self {
            action: "action".into(),
            low_dim: None,
            images: None,
            conditions: Vec::new(),
            expert: "diffusion_policy_replay".into(),
        }
    }
}

/// What [`import_replay_buffer`] did.
#[derive(Debug, Clone, PartialEq)]
pub struct ImportReport {
    /// Episodes written.
    pub episodes: usize,
    /// Steps written.
    pub steps: usize,
    /// The new store's keys.
    pub keys: Vec<KeySpec>,
    /// Arrays of `data/` left out, each with the reason.
    pub skipped: Vec<(String, String)>,
}

/// A `data/` array as found: its per-step shape and Zarr dtype.
struct Found {
    dtype: String,
    trailing: Vec<usize>,
}

const FLOATS: [&str; 2] = ["<f4", "<f8"];
const NUMBERS: [&str; 9] = [
    "<f4", "<f8", "<i8", "<i4", "<i2", "|i1", "|u1", "<u2", "<u4",
];

/// Imports the replay buffer at `src` into a new olx store at `dst` (see the module docs).
///
/// Errors: [`DatasetError::NoStore`] when `src` is not a directory;
/// [`DatasetError::MissingArray`] when `meta/episode_ends`, the action or a named key is
/// absent; [`DatasetError::ArrayDtype`] for a key of a type its role cannot hold (a non-numeric
/// action, an image that is not bytes); [`DatasetError::InvalidShape`] for an image not
/// `(H, W, 3)`; [`DatasetError::EpisodeEndsNotIncreasing`] and
/// [`DatasetError::EpisodeEndsPastData`] for episode ends that do not fit the data;
/// [`DatasetError::NonFinite`] for a NaN in the data; [`DatasetError::StoreExists`] when
/// `dst` exists and is not empty. A failure after the first episode leaves `dst` a readable
/// store of the episodes imported before it.
pub fn import_replay_buffer(src: &Path, dst: &Path, spec: &ReplayImport) -> Result<ImportReport> {
    if !src.is_dir() {
        return Err(DatasetError::NoStore {
            path: src.to_path_buf(),
        });
    }
    let found = data_arrays(src)?;
    let get = |name: &str| {
        found.get(name).ok_or_else(|| DatasetError::MissingArray {
            array: format!("data/{name}"),
        })
    };
    let mut keys = Vec::new();
    let mut add = |name: &str, kind: KeyKind, allowed: &[&str]| -> Result<()> {
        let f = get(name)?;
        if !allowed.contains(&f.dtype.as_str()) {
            return Err(DatasetError::ArrayDtype {
                array: format!("data/{name}"),
                expected: allowed.join(" or "),
                found: f.dtype.clone(),
            });
        }
        keys.push(KeySpec {
            name: name.to_string(),
            kind,
            shape: f.trailing.clone(),
        });
        Ok(())
    };
    add(&spec.action, KeyKind::Action, &NUMBERS)?;
    for c in &spec.conditions {
        add(c, KeyKind::Condition, &NUMBERS)?;
    }
    let taken = |name: &str| name == spec.action || spec.conditions.iter().any(|c| c == name);
    let is_image = |f: &Found| f.dtype == "|u1" && f.trailing.len() == 3 && f.trailing[2] == 3;
    let mut skipped = Vec::new();
    let images: Vec<String> = match &spec.images {
        Some(list) => list.clone(),
        None => found
            .iter()
            .filter(|(n, f)| !taken(n) && is_image(f))
            .map(|(n, _)| n.clone())
            .collect(),
    };
    for name in &images {
        add(name, KeyKind::Image, &["|u1"])?;
    }
    let low_dim: Vec<String> = match &spec.low_dim {
        Some(list) => list.clone(),
        None => {
            let mut list = Vec::new();
            for (n, f) in &found {
                if taken(n) || images.contains(n) {
                    continue;
                }
                if FLOATS.contains(&f.dtype.as_str()) {
                    list.push(n.clone());
                } else {
                    skipped.push((
                        n.clone(),
                        format!(
                            "dtype {} per-step shape {:?}: not a float array or an (H, W, 3) \
                             byte image; name it in `low_dim` to import it as f32",
                            f.dtype, f.trailing
                        ),
                    ));
                }
            }
            list
        }
    };
    for name in &low_dim {
        add(name, KeyKind::LowDim, &NUMBERS)?;
    }
    if let Some(list) = &spec.low_dim {
        for n in found.keys() {
            if !taken(n) && !images.contains(n) && !list.contains(n) {
                skipped.push((n.clone(), "not named in `low_dim`".into()));
            }
        }
    }
    let schema = Schema::new(keys)?;

    let ends = episode_ends(src)?;
    let n_steps = ends.last().copied().unwrap_or(0) as u64;
    let storage = open_storage(src, false)?;
    let mut arrays = BTreeMap::new();
    for k in schema.keys() {
        let path = format!("data/{}", k.name);
        let header = read_zarray(src, &path)?;
        if header.shape[0] < n_steps {
            return Err(DatasetError::EpisodeEndsPastData {
                array: path,
                end: n_steps,
                len: header.shape[0],
            });
        }
        let arr = Array::open(storage.clone(), &format!("/{path}"))
            .map_err(|e| DatasetError::zarr(&path, e))?;
        // The array's own per-step dims (none for a scalar per step).
        let own: Vec<usize> = header.shape[1..].iter().map(|&d| d as usize).collect();
        arrays.insert(k.name.clone(), (arr, header.dtype, own));
    }

    let mut store = EpisodeStore::create(dst, schema.clone())?;
    let mut start = 0usize;
    for (i, &end) in ends.iter().enumerate() {
        let mut data = BTreeMap::new();
        for k in schema.keys() {
            let (arr, dtype, own) = &arrays[&k.name];
            let path = format!("data/{}", k.name);
            let subset = rows_subset(start as u64..end as u64, own);
            let mut shape = vec![end - start];
            shape.extend(&k.shape);
            let values = if k.kind == KeyKind::Image {
                let v: Vec<u8> = arr
                    .retrieve_array_subset(&subset)
                    .map_err(|e| DatasetError::zarr(&path, e))?;
                ArrayData::U8(to_array(shape, v, &path)?)
            } else {
                let v = read_as_f32(arr, dtype, &subset, &path)?;
                ArrayData::F32(to_array(shape, v, &path)?)
            };
            data.insert(k.name.clone(), values);
        }
        let meta = EpisodeMeta {
            seed: i as u64,
            expert: spec.expert.clone(),
            expert_config: serde_json::json!({
                "format": "diffusion_policy ReplayBuffer",
                "source": src.display().to_string(),
            }),
            success: true,
            extra: serde_json::json!({ "source_episode": i }),
        };
        store.append_episode(&Episode::new(&schema, data, meta)?)?;
        start = end;
    }
    Ok(ImportReport {
        episodes: ends.len(),
        steps: start,
        keys: schema.keys().to_vec(),
        skipped,
    })
}

/// The arrays directly under `src/data/`, by name.
fn data_arrays(src: &Path) -> Result<BTreeMap<String, Found>> {
    let dir = src.join("data");
    let entries = std::fs::read_dir(&dir).map_err(|e| DatasetError::io(&dir, e))?;
    let mut found = BTreeMap::new();
    for entry in entries {
        let entry = entry.map_err(|e| DatasetError::io(&dir, e))?;
        if !entry.path().join(".zarray").is_file() {
            continue;
        }
        let name = entry.file_name().to_string_lossy().into_owned();
        let header = read_zarray(src, &format!("data/{name}"))?;
        if header.shape.is_empty() {
            return Err(DatasetError::ArrayShape {
                array: format!("data/{name}"),
                expected: vec![],
                found: header.shape,
            });
        }
        let mut trailing: Vec<usize> = header.shape[1..].iter().map(|&d| d as usize).collect();
        if trailing.is_empty() {
            // A scalar per step becomes a 1-vector.
            trailing.push(1);
        }
        found.insert(
            name,
            Found {
                dtype: header.dtype,
                trailing,
            },
        );
    }
    Ok(found)
}

/// `meta/episode_ends`, checked to be positive and increasing.
fn episode_ends(src: &Path) -> Result<Vec<usize>> {
    let header = read_zarray(src, EPISODE_ENDS)?;
    if header.dtype != "<i8" || header.shape.len() != 1 {
        return Err(DatasetError::ArrayDtype {
            array: EPISODE_ENDS.into(),
            expected: "<i8 of shape (n_episodes,)".into(),
            found: format!("{} of shape {:?}", header.dtype, header.shape),
        });
    }
    let storage = open_storage(src, false)?;
    let arr = Array::open(storage, &format!("/{EPISODE_ENDS}"))
        .map_err(|e| DatasetError::zarr(EPISODE_ENDS, e))?;
    let raw: Vec<i64> = arr
        .retrieve_array_subset(&rows_subset(0..header.shape[0], &[]))
        .map_err(|e| DatasetError::zarr(EPISODE_ENDS, e))?;
    let mut prev = 0i64;
    for (index, &value) in raw.iter().enumerate() {
        if value <= prev {
            return Err(DatasetError::EpisodeEndsNotIncreasing {
                index,
                previous: prev,
                value,
            });
        }
        prev = value;
    }
    Ok(raw.into_iter().map(|e| e as usize).collect())
}

fn read_as_f32(
    arr: &ZArray,
    dtype: &str,
    subset: &zarrs::array::ArraySubset,
    path: &str,
) -> Result<Vec<f32>> {
    let err = |e: zarrs::array::ArrayError| DatasetError::zarr(path, e);
    Ok(match dtype {
        "<f4" => arr.retrieve_array_subset::<Vec<f32>>(subset).map_err(err)?,
        "<f8" => convert(arr.retrieve_array_subset::<Vec<f64>>(subset).map_err(err)?),
        "<i8" => convert(arr.retrieve_array_subset::<Vec<i64>>(subset).map_err(err)?),
        "<i4" => convert(arr.retrieve_array_subset::<Vec<i32>>(subset).map_err(err)?),
        "<i2" => convert(arr.retrieve_array_subset::<Vec<i16>>(subset).map_err(err)?),
        "|i1" => convert(arr.retrieve_array_subset::<Vec<i8>>(subset).map_err(err)?),
        "|u1" => convert(arr.retrieve_array_subset::<Vec<u8>>(subset).map_err(err)?),
        "<u2" => convert(arr.retrieve_array_subset::<Vec<u16>>(subset).map_err(err)?),
        "<u4" => convert(arr.retrieve_array_subset::<Vec<u32>>(subset).map_err(err)?),
        other => {
            return Err(DatasetError::ArrayDtype {
                array: path.to_string(),
                expected: NUMBERS.join(" or "),
                found: other.to_string(),
            })
        }
    })
}

fn convert<T: num_like::ToF32>(v: Vec<T>) -> Vec<f32> {
    v.into_iter().map(num_like::ToF32::to_f32).collect()
}

mod num_like {
    /// Lossy conversion to `f32` (the store's element type).
    pub trait ToF32 {
        fn to_f32(self) -> f32;
    }
    macro_rules! to_f32 {
        ($($t:ty),*) => {$(
            impl ToF32 for $t {
                fn to_f32(self) -> f32 {
                    self as f32
                }
            }
        )*};
    }
    to_f32!(f64, i64, i32, i16, i8, u8, u16, u32);
}

fn to_array<T>(shape: Vec<usize>, values: Vec<T>, path: &str) -> Result<ArrayD<T>> {
    ArrayD::from_shape_vec(IxDyn(&shape), values).map_err(|e| DatasetError::zarr(path, e))
}
