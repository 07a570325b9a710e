//! LeRobotDataset v3.0 interchange: export an olx [`EpisodeStore`] as a LeRobot dataset
//! folder, and import one into a new store.
//!
//! The layout written is LeRobot's v3.0 (`CODEBASE_VERSION = "v3.0"`):
//!
//! ```text
//! meta/info.json                         features, fps, totals, paths
//! meta/stats.json                        min, max, mean, std, count per feature
//! meta/tasks.parquet                     the task strings (pandas index) and task_index
//! meta/episodes/chunk-000/file-000.parquet   one row per episode: length, row range, file
//! data/chunk-000/file-000.parquet        one row per frame, many episodes per file
//! ```
//!
//! Frames carry LeRobot's default columns (`timestamp`, `frame_index`, `episode_index`,
//! `index`, `task_index`) and the store's keys:
//!
//! - the low-dim observation keys, concatenated in schema order, as `observation.state`, its
//!   `names` saying which key each entry came from (`agent_pos.0`, `agent_pos.1`, …);
//! - each image key `k` as `observation.images.k` (dtype `image`: PNG bytes in the Parquet
//!   file, as LeRobot stores images when it does not encode videos);
//! - each conditioning key `k` as `condition.k`; the action as `action`.
//!
//! The episode rows also hold each episode's olx metadata (`olx/meta`, JSON), so an export
//! imported again gives back the same store: the import splits `observation.state` back into
//! its keys by those names. A dataset made elsewhere imports with each `observation.<name>`
//! float feature as low-dim key `<name>` (`observation.state` → `state`), each image feature
//! `observation.images.<cam>` as image key `<cam>`, and `action` as the action. Video
//! features are not decoded (they are reported as skipped); re-encode such a dataset with
//! images, or name only its state features.
//!
//! ```no_run
//! use olx_core::dataset::{export_lerobot, import_lerobot, LeRobotExport, LeRobotImport};
//!
//! let r = export_lerobot(
//!     "demos/pusht.zarr".as_ref(),
//!     "lerobot/pusht".as_ref(),
//!     &LeRobotExport { task: "push the T onto its target".into(), ..LeRobotExport::default() },
//! )?;
//! println!("{} episodes, {} frames", r.episodes, r.frames);
//! import_lerobot("lerobot/pusht".as_ref(), "demos/back.zarr".as_ref(), &LeRobotImport::default())?;
//! # Ok::<(), olx_core::dataset::DatasetError>(())
//! ```

use std::collections::BTreeMap;
use std::fs::File;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use arrow_array::builder::{ListBuilder, StringBuilder};
use arrow_array::{
    Array, ArrayRef, BinaryArray, FixedSizeListArray, Float32Array, Float64Array, GenericListArray,
    GenericStringArray, Int64Array, LargeBinaryArray, LargeListArray, LargeStringArray, ListArray,
    OffsetSizeTrait, RecordBatch, StringArray, StructArray,
};
use arrow_schema::{DataType, Field, Fields, Schema as ArrowSchema};
use ndarray::{ArrayD, IxDyn};
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;
use parquet::arrow::ArrowWriter;
use parquet::file::metadata::KeyValue;
use parquet::file::properties::WriterProperties;
use serde::{Deserialize, Serialize};
use serde_json::{json, Value};

use super::episode::{ArrayData, Episode, EpisodeMeta};
use super::error::{DatasetError, Result};
use super::schema::{KeyKind, KeySpec, Schema};
use super::store::EpisodeStore;

/// The codebase version written into `meta/info.json`.
pub const LEROBOT_VERSION: &str = "v3.0";
/// LeRobot's data path template.
const DATA_PATH: &str = "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet";
/// Files per chunk folder (LeRobot's `DEFAULT_CHUNK_SIZE`).
const CHUNK_SIZE: usize = 1000;
const STATE: &str = "observation.state";
const IMAGES: &str = "observation.images.";
const CONDITION: &str = "condition.";
const OLX_META: &str = "olx/meta";
/// LeRobot's per-frame bookkeeping columns.
const DEFAULT_COLUMNS: [&str; 5] = [
    "timestamp",
    "frame_index",
    "episode_index",
    "index",
    "task_index",
];

/// Settings of [`export_lerobot`] (every field has a default).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LeRobotExport {
    /// The task string of every episode (default `"olx demonstrations"`).
    pub task: String,
    /// Frames per second (default 10, the control rate of olx's scenes).
    pub fps: f64,
    /// `robot_type` in `info.json` (default `"olx"`).
    pub robot_type: String,
    /// A new data file is started after one reaches this many MB (default 100, LeRobot's).
    pub data_file_size_mb: f64,
}

impl Default for LeRobotExport {
    fn default() -> Self {
        Self {
            task: "olx demonstrations".into(),
            fps: 10.0,
            robot_type: "olx".into(),
            data_file_size_mb: 100.0,
        }
    }
}

/// Settings of [`import_lerobot`] (every field has a default).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LeRobotImport {
    /// The action feature (default `"action"`).
    pub action: String,
    /// Features imported; default `None`: every float `observation.*` and `condition.*`
    /// feature and every `image` feature.
    pub features: Option<Vec<String>>,
    /// Split `observation.state` into the keys its `names` give (`key.0`, `key.1`, …) when
    /// they all have that form, as an olx export writes them (default `true`).
    pub split_state: bool,
    /// The expert name recorded for episodes without olx metadata (default `"lerobot"`).
    pub expert: String,
}

impl Default for LeRobotImport {
    fn default() -> Self {
        Self {
            action: "action".into(),
            features: None,
            split_state: true,
            expert: "lerobot".into(),
        }
    }
}

/// What an export or import did.
#[derive(Debug, Clone, PartialEq)]
pub struct LeRobotReport {
    /// Episodes written.
    pub episodes: usize,
    /// Frames written.
    pub frames: usize,
    /// Data files written (export) or read (import).
    pub data_files: usize,
    /// The features written (export) or the store keys made (import), with their shapes.
    pub features: Vec<(String, Vec<usize>)>,
    /// Features left out, each with the reason (import).
    pub skipped: Vec<(String, String)>,
}

fn pq_err(file: &Path, e: impl std::fmt::Display) -> DatasetError {
    DatasetError::Parquet {
        file: file.display().to_string(),
        message: e.to_string(),
    }
}

fn bad(file: &str, detail: impl Into<String>) -> DatasetError {
    DatasetError::BadMetadata {
        file: file.to_string(),
        detail: detail.into(),
    }
}

/// A column of a data file being written: its field and per-frame values.
enum Column {
    F32 { dim: usize, values: Vec<f32> },
    I64(Vec<i64>),
    Png(Vec<Vec<u8>>),
}

impl Column {
    fn field_and_array(self, name: &str) -> (Field, ArrayRef) {
        match self {
            Column::F32 { dim: 1, values } => (
                Field::new(name, DataType::Float32, false),
                Arc::new(Float32Array::from(values)),
            ),
            Column::F32 { dim, values } => {
                let item = Arc::new(Field::new("item", DataType::Float32, true));
                let arr = FixedSizeListArray::try_new(
                    item.clone(),
                    dim as i32,
                    Arc::new(Float32Array::from(values)),
                    None,
                )
                .expect("values are dim × frames");
                (
                    Field::new(name, DataType::FixedSizeList(item, dim as i32), false),
                    Arc::new(arr),
                )
            }
            Column::I64(values) => (
                Field::new(name, DataType::Int64, false),
                Arc::new(Int64Array::from(values)),
            ),
            Column::Png(pngs) => {
                let fields = image_fields();
                let n = pngs.len();
                let bytes = BinaryArray::from_iter_values(pngs.iter());
                let paths = StringArray::from(vec![None::<&str>; n]);
                let arr = StructArray::try_new(
                    fields.clone(),
                    vec![Arc::new(bytes), Arc::new(paths)],
                    None,
                )
                .expect("both children have n rows");
                (
                    Field::new(name, DataType::Struct(fields), true),
                    Arc::new(arr),
                )
            }
        }
    }
}

/// Hugging Face's `Image` feature: `struct<bytes: binary, path: string>`.
fn image_fields() -> Fields {
    Fields::from(vec![
        Field::new("bytes", DataType::Binary, true),
        Field::new("path", DataType::Utf8, true),
    ])
}

fn write_parquet(path: &Path, batch: &RecordBatch, kv: Option<Vec<KeyValue>>) -> Result<()> {
    if let Some(dir) = path.parent() {
        std::fs::create_dir_all(dir).map_err(|e| DatasetError::io(dir, e))?;
    }
    let file = File::create(path).map_err(|e| DatasetError::io(path, e))?;
    let props = WriterProperties::builder()
        .set_compression(parquet::basic::Compression::SNAPPY)
        .set_key_value_metadata(kv)
        .build();
    let mut w =
        ArrowWriter::try_new(file, batch.schema(), Some(props)).map_err(|e| pq_err(path, e))?;
    w.write(batch).map_err(|e| pq_err(path, e))?;
    w.close().map_err(|e| pq_err(path, e))?;
    Ok(())
}

fn batch(columns: Vec<(String, Column)>) -> RecordBatch {
    let (fields, arrays): (Vec<Field>, Vec<ArrayRef>) = columns
        .into_iter()
        .map(|(name, c)| c.field_and_array(&name))
        .unzip();
    RecordBatch::try_new(Arc::new(ArrowSchema::new(fields)), arrays).expect("columns agree")
}

/// Running min, max, sum and sum of squares per entry of a feature.
struct Stats {
    min: Vec<f64>,
    max: Vec<f64>,
    sum: Vec<f64>,
    sq: Vec<f64>,
    count: u64,
}

impl Stats {
    fn new(dim: usize) -> Self {
        Self {
            min: vec![f64::INFINITY; dim],
            max: vec![f64::NEG_INFINITY; dim],
            sum: vec![0.0; dim],
            sq: vec![0.0; dim],
            count: 0,
        }
    }

    /// Adds frames of `dim` values each.
    fn add(&mut self, values: impl IntoIterator<Item = f64>) {
        let dim = self.min.len();
        for (i, v) in values.into_iter().enumerate() {
            let j = i % dim;
            self.min[j] = self.min[j].min(v);
            self.max[j] = self.max[j].max(v);
            self.sum[j] += v;
            self.sq[j] += v * v;
            if j == dim - 1 {
                self.count += 1;
            }
        }
    }

    /// LeRobot's stats entry; image stats are per channel with shape `(3, 1, 1)`.
    fn to_json(&self, image: bool) -> Value {
        let n = self.count.max(1) as f64;
        let mean: Vec<f64> = self.sum.iter().map(|s| s / n).collect();
        let std: Vec<f64> = self
            .sq
            .iter()
            .zip(&mean)
            .map(|(q, m)| (q / n - m * m).max(0.0).sqrt())
            .collect();
        let shape = |v: &[f64]| -> Value {
            if image {
                json!(v.iter().map(|x| vec![vec![*x]]).collect::<Vec<_>>())
            } else {
                json!(v)
            }
        };
        json!({
            "min": shape(&self.min),
            "max": shape(&self.max),
            "mean": shape(&mean),
            "std": shape(&std),
            "count": [self.count],
        })
    }
}

fn encode_png(pixels: &[u8], height: usize, width: usize) -> Vec<u8> {
    let mut out = Vec::new();
    let mut enc = png::Encoder::new(&mut out, width as u32, height as u32);
    enc.set_color(png::ColorType::Rgb);
    enc.set_depth(png::BitDepth::Eight);
    let mut w = enc.write_header().expect("writing into memory");
    w.write_image_data(pixels).expect("pixels are H × W × 3");
    drop(w);
    out
}

fn decode_png(bytes: &[u8], what: &str) -> Result<(Vec<u8>, [usize; 3])> {
    let bad_png = |e: String| bad(what, format!("not a readable PNG image: {e}"));
    let mut dec = png::Decoder::new(std::io::Cursor::new(bytes));
    dec.set_transformations(png::Transformations::EXPAND | png::Transformations::STRIP_16);
    let mut reader = dec.read_info().map_err(|e| bad_png(e.to_string()))?;
    let mut buf = vec![0; reader.output_buffer_size().unwrap_or(0)];
    let info = reader
        .next_frame(&mut buf)
        .map_err(|e| bad_png(e.to_string()))?;
    buf.truncate(info.buffer_size());
    let (h, w) = (info.height as usize, info.width as usize);
    let rgb = match info.color_type {
        png::ColorType::Rgb => buf,
        png::ColorType::Rgba => buf
            .chunks_exact(4)
            .flat_map(|p| [p[0], p[1], p[2]])
            .collect(),
        png::ColorType::Grayscale => buf.iter().flat_map(|&g| [g, g, g]).collect(),
        png::ColorType::GrayscaleAlpha => buf
            .chunks_exact(2)
            .flat_map(|p| [p[0], p[0], p[0]])
            .collect(),
        other => return Err(bad_png(format!("colour type {other:?}"))),
    };
    Ok((rgb, [h, w, 3]))
}

/// Exports the store at `store` as a LeRobotDataset v3.0 folder at `out` (see the module
/// docs). The folder is written under a temporary name and renamed when complete, so `out`
/// is either absent or a whole dataset.
///
/// Errors: [`DatasetError::StoreExists`] when `out` exists, [`DatasetError::Config`] for a
/// non-positive `fps` or file size, the store's read errors, [`DatasetError::Io`] and
/// [`DatasetError::Parquet`] when writing fails.
pub fn export_lerobot(store: &Path, out: &Path, opts: &LeRobotExport) -> Result<LeRobotReport> {
    if out.exists() {
        return Err(DatasetError::StoreExists {
            path: out.to_path_buf(),
        });
    }
    let positive = |x: f64| x.is_finite() && x > 0.0;
    if !positive(opts.fps) || !positive(opts.data_file_size_mb) {
        return Err(DatasetError::Config(format!(
            "fps ({}) and data_file_size_mb ({}) must be positive",
            opts.fps, opts.data_file_size_mb
        )));
    }
    let src = EpisodeStore::open(store)?;
    let schema = src.schema().clone();
    let low: Vec<&KeySpec> = schema.of_kind(KeyKind::LowDim).collect();
    let images: Vec<&KeySpec> = schema.of_kind(KeyKind::Image).collect();
    let conds: Vec<&KeySpec> = schema.of_kind(KeyKind::Condition).collect();
    let action = schema.action().clone();
    let state_dim: usize = low.iter().map(|k| k.step_len()).sum();

    let tmp = tmp_dir(out);
    if tmp.exists() {
        std::fs::remove_dir_all(&tmp).map_err(|e| DatasetError::io(&tmp, e))?;
    }
    let result = write_export(&src, &tmp, opts, &low, &images, &conds, &action, state_dim);
    match result {
        Ok(report) => {
            std::fs::rename(&tmp, out).map_err(|e| DatasetError::io(out, e))?;
            Ok(report)
        }
        Err(e) => {
            let _ = std::fs::remove_dir_all(&tmp);
            Err(e)
        }
    }
}

fn tmp_dir(out: &Path) -> PathBuf {
    let mut name = out.file_name().unwrap_or_default().to_os_string();
    name.push(format!(".partial-{}", std::process::id()));
    out.with_file_name(name)
}

/// Frames of the data file being filled.
#[derive(Default)]
struct DataFile {
    state: Vec<f32>,
    action: Vec<f32>,
    conds: BTreeMap<String, Vec<f32>>,
    pngs: BTreeMap<String, Vec<Vec<u8>>>,
    timestamp: Vec<f32>,
    frame_index: Vec<i64>,
    episode_index: Vec<i64>,
    index: Vec<i64>,
    bytes: usize,
}

#[allow(clippy::too_many_arguments)]
fn write_export(
    src: &EpisodeStore,
    dir: &Path,
    opts: &LeRobotExport,
    low: &[&KeySpec],
    images: &[&KeySpec],
    conds: &[&KeySpec],
    action: &KeySpec,
    state_dim: usize,
) -> Result<LeRobotReport> {
    let mut stats: BTreeMap<String, (Stats, bool)> = BTreeMap::new();
    let mut stat = |name: &str, dim: usize, image: bool| {
        stats
            .entry(name.to_string())
            .or_insert_with(|| (Stats::new(dim), image));
    };
    if state_dim > 0 {
        stat(STATE, state_dim, false);
    }
    stat("action", action.step_len(), false);
    for k in conds {
        stat(&format!("{CONDITION}{}", k.name), k.step_len(), false);
    }
    for k in images {
        stat(&format!("{IMAGES}{}", k.name), 3, true);
    }
    for c in DEFAULT_COLUMNS {
        stat(c, 1, false);
    }

    let limit = (opts.data_file_size_mb * 1024.0 * 1024.0) as usize;
    let mut file = DataFile::default();
    let mut file_index = 0usize;
    let mut episode_rows = Vec::new();
    let mut global = 0i64;
    let flush = |file: &mut DataFile, file_index: usize| -> Result<()> {
        let mut cols: Vec<(String, Column)> = Vec::new();
        if state_dim > 0 {
            cols.push((
                STATE.into(),
                Column::F32 {
                    dim: state_dim,
                    values: std::mem::take(&mut file.state),
                },
            ));
        }
        for k in images {
            let name = format!("{IMAGES}{}", k.name);
            cols.push((
                name,
                Column::Png(file.pngs.remove(&k.name).unwrap_or_default()),
            ));
        }
        for k in conds {
            cols.push((
                format!("{CONDITION}{}", k.name),
                Column::F32 {
                    dim: k.step_len(),
                    values: file.conds.remove(&k.name).unwrap_or_default(),
                },
            ));
        }
        cols.push((
            "action".into(),
            Column::F32 {
                dim: action.step_len(),
                values: std::mem::take(&mut file.action),
            },
        ));
        cols.push((
            "timestamp".into(),
            Column::F32 {
                dim: 1,
                values: std::mem::take(&mut file.timestamp),
            },
        ));
        let n = file.frame_index.len();
        cols.push((
            "frame_index".into(),
            Column::I64(std::mem::take(&mut file.frame_index)),
        ));
        cols.push((
            "episode_index".into(),
            Column::I64(std::mem::take(&mut file.episode_index)),
        ));
        cols.push(("index".into(), Column::I64(std::mem::take(&mut file.index))));
        cols.push(("task_index".into(), Column::I64(vec![0; n])));
        file.bytes = 0;
        let (chunk, f) = (file_index / CHUNK_SIZE, file_index % CHUNK_SIZE);
        let path = dir.join(format!("data/chunk-{chunk:03}/file-{f:03}.parquet"));
        write_parquet(&path, &batch(cols), None)
    };

    for e in 0..src.n_episodes() {
        let ep = src.episode(e)?;
        let len = ep.len();
        let from = global;
        let lows: Vec<_> = low
            .iter()
            .map(|k| ep.f32(&k.name).expect("schema key"))
            .collect();
        for t in 0..len {
            for a in &lows {
                file.state.extend(a.index_axis(ndarray::Axis(0), t).iter());
            }
            file.timestamp.push((t as f64 / opts.fps) as f32);
            file.frame_index.push(t as i64);
            file.episode_index.push(e as i64);
            file.index.push(global);
            global += 1;
        }
        let a = ep.f32(&action.name).expect("schema action");
        file.action.extend(a.iter());
        for k in conds {
            let c = ep.f32(&k.name).expect("schema key");
            file.conds
                .entry(k.name.clone())
                .or_default()
                .extend(c.iter());
        }
        for k in images {
            let img = ep.u8(&k.name).expect("schema key");
            let (h, w) = (k.shape[0], k.shape[1]);
            let st = &mut stats
                .get_mut(&format!("{IMAGES}{}", k.name))
                .expect("added")
                .0;
            for t in 0..len {
                let frame = img.index_axis(ndarray::Axis(0), t);
                let pixels: Vec<u8> = frame.iter().copied().collect();
                st.add(pixels.iter().map(|&p| p as f64 / 255.0));
                let png = encode_png(&pixels, h, w);
                file.bytes += png.len();
                file.pngs.entry(k.name.clone()).or_default().push(png);
            }
        }
        file.bytes += len * 4 * (state_dim + action.step_len() + 8);
        // Statistics over this episode's frames.
        let start = file.timestamp.len() - len;
        if state_dim > 0 {
            let s = &file.state[start * state_dim..];
            stats
                .get_mut(STATE)
                .expect("added")
                .0
                .add(s.iter().map(|&v| v as f64));
        }
        stats
            .get_mut("action")
            .expect("added")
            .0
            .add(a.iter().map(|&v| v as f64));
        for k in conds {
            let c = ep.f32(&k.name).expect("schema key");
            stats
                .get_mut(&format!("{CONDITION}{}", k.name))
                .expect("added")
                .0
                .add(c.iter().map(|&v| v as f64));
        }
        for (c, vals) in [
            (
                "timestamp",
                file.timestamp[start..]
                    .iter()
                    .map(|&v| v as f64)
                    .collect::<Vec<_>>(),
            ),
            (
                "frame_index",
                file.frame_index[start..]
                    .iter()
                    .map(|&v| v as f64)
                    .collect(),
            ),
            ("episode_index", vec![e as f64; len]),
            (
                "index",
                file.index[start..].iter().map(|&v| v as f64).collect(),
            ),
            ("task_index", vec![0.0; len]),
        ] {
            stats.get_mut(c).expect("added").0.add(vals);
        }
        episode_rows.push((e, len, file_index, from, global, ep.meta().clone()));
        if file.bytes >= limit {
            flush(&mut file, file_index)?;
            file_index += 1;
        }
    }
    let data_files = if file.frame_index.is_empty() && file_index > 0 {
        file_index
    } else {
        flush(&mut file, file_index)?;
        file_index + 1
    };

    write_episodes(dir, &episode_rows, &opts.task)?;
    write_tasks(dir, &opts.task)?;

    // info.json
    let mut features = serde_json::Map::new();
    let mut report_features = Vec::new();
    let names = |key: &KeySpec| -> Vec<String> {
        (0..key.step_len())
            .map(|i| format!("{}.{i}", key.name))
            .collect()
    };
    if state_dim > 0 {
        let n: Vec<String> = low.iter().flat_map(|k| names(k)).collect();
        features.insert(
            STATE.into(),
            json!({"dtype": "float32", "shape": [state_dim], "names": n}),
        );
        report_features.push((STATE.to_string(), vec![state_dim]));
    }
    for k in images {
        let name = format!("{IMAGES}{}", k.name);
        features.insert(
            name.clone(),
            json!({"dtype": "image", "shape": k.shape, "names": ["height", "width", "channels"]}),
        );
        report_features.push((name, k.shape.clone()));
    }
    for k in conds {
        let name = format!("{CONDITION}{}", k.name);
        features.insert(
            name.clone(),
            json!({"dtype": "float32", "shape": [k.step_len()], "names": names(k)}),
        );
        report_features.push((name, vec![k.step_len()]));
    }
    features.insert(
        "action".into(),
        json!({"dtype": "float32", "shape": [action.step_len()], "names": names(action)}),
    );
    report_features.push(("action".into(), vec![action.step_len()]));
    features.insert(
        "timestamp".into(),
        json!({"dtype": "float32", "shape": [1], "names": null}),
    );
    for c in &DEFAULT_COLUMNS[1..] {
        features.insert(
            (*c).into(),
            json!({"dtype": "int64", "shape": [1], "names": null}),
        );
    }
    let n_episodes = src.n_episodes();
    let info = json!({
        "codebase_version": LEROBOT_VERSION,
        "robot_type": opts.robot_type,
        "total_episodes": n_episodes,
        "total_frames": global,
        "total_tasks": 1,
        "chunks_size": CHUNK_SIZE,
        "data_files_size_in_mb": opts.data_file_size_mb,
        "video_files_size_in_mb": 200,
        // LeRobot writes an integer rate; a fractional one is kept as it is.
        "fps": if opts.fps.fract() == 0.0 { json!(opts.fps as i64) } else { json!(opts.fps) },
        "splits": {"train": format!("0:{n_episodes}")},
        "data_path": DATA_PATH,
        "video_path": null,
        "features": features,
    });
    write_json(&dir.join("meta/info.json"), &info)?;
    let stats: serde_json::Map<String, Value> = stats
        .iter()
        .map(|(k, (s, image))| (k.clone(), s.to_json(*image)))
        .collect();
    write_json(&dir.join("meta/stats.json"), &Value::Object(stats))?;
    Ok(LeRobotReport {
        episodes: n_episodes,
        frames: global as usize,
        data_files,
        features: report_features,
        skipped: Vec::new(),
    })
}

fn write_json(path: &Path, value: &Value) -> Result<()> {
    if let Some(dir) = path.parent() {
        std::fs::create_dir_all(dir).map_err(|e| DatasetError::io(dir, e))?;
    }
    let text = serde_json::to_vec_pretty(value).expect("JSON values serialize");
    std::fs::write(path, text).map_err(|e| DatasetError::io(path, e))
}

type EpisodeRow = (usize, usize, usize, i64, i64, EpisodeMeta);

fn write_episodes(dir: &Path, rows: &[EpisodeRow], task: &str) -> Result<()> {
    let mut tasks = ListBuilder::new(StringBuilder::new());
    for _ in rows {
        tasks.values().append_value(task);
        tasks.append(true);
    }
    let i64s = |f: &dyn Fn(&EpisodeRow) -> i64| Column::I64(rows.iter().map(f).collect());
    let mut cols: Vec<(String, Column)> = vec![
        ("episode_index".into(), i64s(&|r| r.0 as i64)),
        ("length".into(), i64s(&|r| r.1 as i64)),
        (
            "data/chunk_index".into(),
            i64s(&|r| (r.2 / CHUNK_SIZE) as i64),
        ),
        (
            "data/file_index".into(),
            i64s(&|r| (r.2 % CHUNK_SIZE) as i64),
        ),
        ("dataset_from_index".into(), i64s(&|r| r.3)),
        ("dataset_to_index".into(), i64s(&|r| r.4)),
        ("meta/episodes/chunk_index".into(), i64s(&|_| 0)),
        ("meta/episodes/file_index".into(), i64s(&|_| 0)),
    ];
    let (mut fields, mut arrays): (Vec<Field>, Vec<ArrayRef>) =
        cols.drain(..).map(|(n, c)| c.field_and_array(&n)).unzip();
    let tasks = tasks.finish();
    fields.insert(1, Field::new("tasks", tasks.data_type().clone(), true));
    arrays.insert(1, Arc::new(tasks));
    let metas: Vec<String> = rows
        .iter()
        .map(|r| serde_json::to_string(&r.5).expect("metadata serializes"))
        .collect();
    fields.push(Field::new(OLX_META, DataType::Utf8, false));
    arrays.push(Arc::new(StringArray::from(metas)));
    let batch =
        RecordBatch::try_new(Arc::new(ArrowSchema::new(fields)), arrays).expect("columns agree");
    write_parquet(
        &dir.join("meta/episodes/chunk-000/file-000.parquet"),
        &batch,
        None,
    )
}

/// `meta/tasks.parquet` as pandas writes a frame indexed by the task strings, so that
/// LeRobot's `pd.read_parquet` gets them back as the index.
fn write_tasks(dir: &Path, task: &str) -> Result<()> {
    let fields = vec![
        Field::new("task_index", DataType::Int64, false),
        Field::new("__index_level_0__", DataType::Utf8, false),
    ];
    let arrays: Vec<ArrayRef> = vec![
        Arc::new(Int64Array::from(vec![0])),
        Arc::new(StringArray::from(vec![task])),
    ];
    let batch =
        RecordBatch::try_new(Arc::new(ArrowSchema::new(fields)), arrays).expect("columns agree");
    let pandas = json!({
        "index_columns": ["__index_level_0__"],
        "column_indexes": [{"name": null, "field_name": null, "pandas_type": "unicode",
            "numpy_type": "object", "metadata": {"encoding": "UTF-8"}}],
        "columns": [
            {"name": "task_index", "field_name": "task_index", "pandas_type": "int64",
             "numpy_type": "int64", "metadata": null},
            {"name": null, "field_name": "__index_level_0__", "pandas_type": "unicode",
             "numpy_type": "object", "metadata": null}
        ],
        "creator": {"library": "olx", "version": env!("CARGO_PKG_VERSION")},
        "pandas_version": "2.2.3"
    });
    let kv = vec![KeyValue::new("pandas".into(), pandas.to_string())];
    write_parquet(&dir.join("meta/tasks.parquet"), &batch, Some(kv))
}

/// Reads every record batch of a Parquet file.
fn read_parquet(path: &Path) -> Result<Vec<RecordBatch>> {
    let file = File::open(path).map_err(|e| DatasetError::io(path, e))?;
    let reader = ParquetRecordBatchReaderBuilder::try_new(file)
        .map_err(|e| pq_err(path, e))?
        .build()
        .map_err(|e| pq_err(path, e))?;
    reader
        .collect::<std::result::Result<Vec<_>, _>>()
        .map_err(|e| pq_err(path, e))
}

fn column<'a>(b: &'a RecordBatch, name: &str, file: &Path) -> Result<&'a ArrayRef> {
    b.column_by_name(name)
        .ok_or_else(|| DatasetError::MissingArray {
            array: format!("{}: column `{name}`", file.display()),
        })
}

/// A float (or int64) array's values as `f32`.
fn float_values(a: &dyn Array, what: &str) -> Result<Vec<f32>> {
    if let Some(f) = a.as_any().downcast_ref::<Float32Array>() {
        return Ok(f.values().to_vec());
    }
    if let Some(f) = a.as_any().downcast_ref::<Float64Array>() {
        return Ok(f.values().iter().map(|&v| v as f32).collect());
    }
    if let Some(f) = a.as_any().downcast_ref::<Int64Array>() {
        return Ok(f.values().iter().map(|&v| v as f32).collect());
    }
    Err(DatasetError::ArrayDtype {
        array: what.to_string(),
        expected: "float32, float64 or int64".into(),
        found: format!("{:?}", a.data_type()),
    })
}

/// A numeric column as `f32`, `dim` values per row: a float column (`dim` 1) or a fixed-size
/// or variable list of floats of length `dim`.
fn floats(col: &ArrayRef, dim: usize, what: &str) -> Result<Vec<f32>> {
    let (values, per_row): (Vec<f32>, Vec<usize>) =
        if let Some(l) = col.as_any().downcast_ref::<FixedSizeListArray>() {
            let inner = l.values().slice(
                l.offset() * l.value_length() as usize,
                l.len() * l.value_length() as usize,
            );
            (
                float_values(inner.as_ref(), what)?,
                vec![l.value_length() as usize; l.len()],
            )
        } else if let Some(l) = col.as_any().downcast_ref::<ListArray>() {
            list_rows(l, what)?
        } else if let Some(l) = col.as_any().downcast_ref::<LargeListArray>() {
            list_rows(l, what)?
        } else {
            (float_values(col.as_ref(), what)?, vec![1; col.len()])
        };
    if let Some(bad_row) = per_row.iter().position(|&n| n != dim) {
        return Err(DatasetError::WrongShape {
            key: what.to_string(),
            expected: vec![dim],
            found: vec![per_row[bad_row]],
        });
    }
    Ok(values)
}

/// The values of a variable-length list column and each row's length.
fn list_rows<O: OffsetSizeTrait>(
    l: &GenericListArray<O>,
    what: &str,
) -> Result<(Vec<f32>, Vec<usize>)> {
    let offs = l.value_offsets();
    let (a, b) = (offs[0].as_usize(), offs[l.len()].as_usize());
    let inner = l.values().slice(a, b - a);
    let lens = offs.windows(2).map(|w| (w[1] - w[0]).as_usize()).collect();
    Ok((float_values(inner.as_ref(), what)?, lens))
}

/// The strings of a string array, whatever its offset width.
fn strings(a: &dyn Array) -> Option<Vec<String>> {
    fn all<O: OffsetSizeTrait>(s: &GenericStringArray<O>) -> Vec<String> {
        (0..s.len()).map(|j| s.value(j).to_string()).collect()
    }
    a.as_any()
        .downcast_ref::<StringArray>()
        .map(all)
        .or_else(|| a.as_any().downcast_ref::<LargeStringArray>().map(all))
}

/// PNG bytes of an image column (`struct<bytes, path>`).
fn png_bytes(col: &ArrayRef, what: &str) -> Result<Vec<Vec<u8>>> {
    let s = col
        .as_any()
        .downcast_ref::<StructArray>()
        .ok_or_else(|| DatasetError::ArrayDtype {
            array: what.to_string(),
            expected: "struct<bytes, path> (an image feature)".into(),
            found: format!("{:?}", col.data_type()),
        })?;
    let bytes = s
        .column_by_name("bytes")
        .ok_or_else(|| DatasetError::MissingArray {
            array: format!("{what}.bytes"),
        })?;
    let get = |i: usize| -> Option<Vec<u8>> {
        if bytes.is_null(i) {
            return None;
        }
        if let Some(b) = bytes.as_any().downcast_ref::<BinaryArray>() {
            return Some(b.value(i).to_vec());
        }
        bytes
            .as_any()
            .downcast_ref::<LargeBinaryArray>()
            .map(|b| b.value(i).to_vec())
    };
    (0..s.len())
        .map(|i| {
            get(i).ok_or_else(|| {
                bad(
                    what,
                    format!(
                        "frame {i} has no embedded image bytes (images kept as files are not read)"
                    ),
                )
            })
        })
        .collect()
}

/// A feature of `info.json`.
struct Feature {
    name: String,
    dtype: String,
    shape: Vec<usize>,
    names: Option<Vec<String>>,
}

fn read_info(src: &Path) -> Result<(Value, Vec<Feature>)> {
    let path = src.join("meta/info.json");
    let text = std::fs::read(&path).map_err(|e| DatasetError::io(&path, e))?;
    let info: Value =
        serde_json::from_slice(&text).map_err(|e| bad("meta/info.json", e.to_string()))?;
    let version = info["codebase_version"].as_str().unwrap_or("");
    if !version.starts_with("v3") {
        return Err(bad(
            "meta/info.json",
            format!("codebase_version {version:?}: only LeRobotDataset v3 is read (convert v2.1 with LeRobot's convert_dataset_v21_to_v30)"),
        ));
    }
    let feats = info["features"]
        .as_object()
        .ok_or_else(|| bad("meta/info.json", "no `features` table"))?;
    let mut out = Vec::new();
    for (name, f) in feats {
        let shape = f["shape"]
            .as_array()
            .map(|s| {
                s.iter()
                    .filter_map(|d| d.as_u64().map(|d| d as usize))
                    .collect()
            })
            .unwrap_or_default();
        let names = f["names"].as_array().map(|n| {
            n.iter()
                .map(|v| v.as_str().unwrap_or_default().to_string())
                .collect()
        });
        out.push(Feature {
            name: name.clone(),
            dtype: f["dtype"].as_str().unwrap_or_default().to_string(),
            shape,
            names,
        });
    }
    Ok((info, out))
}

/// `names` of the form `key.0, key.1, …, other.0, …`, grouped into (key, dim) in order.
fn split_names(names: &[String]) -> Option<Vec<(String, usize)>> {
    let mut groups: Vec<(String, usize)> = Vec::new();
    for n in names {
        let (key, i) = n.rsplit_once('.')?;
        let i: usize = i.parse().ok()?;
        let continues = matches!(groups.last(), Some((k, d)) if k == key && *d == i);
        if continues {
            groups.last_mut().expect("matched").1 += 1;
        } else if i == 0 && !key.is_empty() && !groups.iter().any(|(k, _)| k == key) {
            groups.push((key.to_string(), 1));
        } else {
            return None;
        }
    }
    Some(groups)
}

/// An episode being gathered from the frames: its index, values per float key and per image
/// key, and length.
type Gathered = (
    i64,
    BTreeMap<String, Vec<f32>>,
    BTreeMap<String, Vec<u8>>,
    usize,
);

/// How a dataset feature becomes store keys.
enum Role {
    /// Low-dim keys from slices of one feature: (key, offset, dim).
    LowDim(Vec<(String, usize, usize)>),
    Condition(String),
    Image(String),
    Action,
}

/// Imports the LeRobotDataset v3 folder at `src` into a new olx store at `dst` (see the
/// module docs).
///
/// Errors: [`DatasetError::NoStore`] when `src` is not a folder; [`DatasetError::BadMetadata`]
/// for an `info.json` that is missing, not v3, or without features, and for images that are
/// not embedded PNGs; [`DatasetError::MissingArray`] when the action, a named feature or a
/// column is absent; [`DatasetError::ArrayDtype`] and [`DatasetError::WrongShape`] for a
/// column that does not hold what `info.json` says; [`DatasetError::Parquet`] for an
/// unreadable file; [`DatasetError::StoreExists`] when `dst` exists and is not empty. A
/// failure after the first episode leaves `dst` a readable store of the episodes before it.
pub fn import_lerobot(src: &Path, dst: &Path, spec: &LeRobotImport) -> Result<LeRobotReport> {
    if !src.is_dir() {
        return Err(DatasetError::NoStore {
            path: src.to_path_buf(),
        });
    }
    let (_, features) = read_info(src)?;
    let by_name: BTreeMap<&str, &Feature> = features.iter().map(|f| (f.name.as_str(), f)).collect();
    if let Some(list) = &spec.features {
        for n in list {
            if !by_name.contains_key(n.as_str()) {
                return Err(DatasetError::MissingArray {
                    array: format!("meta/info.json: feature `{n}`"),
                });
            }
        }
    }
    let action = by_name
        .get(spec.action.as_str())
        .ok_or_else(|| DatasetError::MissingArray {
            array: format!("meta/info.json: feature `{}`", spec.action),
        })?;
    let mut keys = vec![KeySpec {
        name: "action".into(),
        kind: KeyKind::Action,
        shape: vec![action.shape.iter().product::<usize>().max(1)],
    }];
    let mut roles: Vec<(String, Role)> = vec![(spec.action.clone(), Role::Action)];
    let mut skipped = Vec::new();
    for f in &features {
        if f.name == spec.action || DEFAULT_COLUMNS.contains(&f.name.as_str()) {
            continue;
        }
        let named = spec.features.as_ref().map(|l| l.contains(&f.name));
        if named == Some(false) {
            skipped.push((f.name.clone(), "not named in `features`".into()));
            continue;
        }
        let is_float = matches!(f.dtype.as_str(), "float32" | "float64");
        let dim = f.shape.iter().product::<usize>().max(1);
        if f.dtype == "image" {
            let key = f.name.strip_prefix(IMAGES).unwrap_or(&f.name).to_string();
            if f.shape.len() != 3 || f.shape[2] != 3 {
                return Err(DatasetError::InvalidShape {
                    key: f.name.clone(),
                    shape: f.shape.clone(),
                    reason: "an image feature must be (H, W, 3)",
                });
            }
            keys.push(KeySpec {
                name: key.clone(),
                kind: KeyKind::Image,
                shape: f.shape.clone(),
            });
            roles.push((f.name.clone(), Role::Image(key)));
        } else if f.dtype == "video" {
            skipped.push((
                f.name.clone(),
                "a video feature: videos are not decoded (store the dataset with images)".into(),
            ));
        } else if is_float && f.name.starts_with(CONDITION) {
            let key = f.name[CONDITION.len()..].to_string();
            keys.push(KeySpec {
                name: key.clone(),
                kind: KeyKind::Condition,
                shape: vec![dim],
            });
            roles.push((f.name.clone(), Role::Condition(key)));
        } else if is_float && (f.name.starts_with("observation.") || named == Some(true)) {
            let base = f.name.strip_prefix("observation.").unwrap_or(&f.name);
            let groups = (spec.split_state && f.name == STATE)
                .then(|| f.names.as_deref().and_then(split_names))
                .flatten()
                .filter(|g| g.iter().map(|(_, d)| d).sum::<usize>() == dim);
            let slices = match groups {
                Some(g) => {
                    let mut off = 0;
                    g.into_iter()
                        .map(|(k, d)| {
                            off += d;
                            (k, off - d, d)
                        })
                        .collect()
                }
                None => vec![(base.to_string(), 0, dim)],
            };
            for (k, _, d) in &slices {
                keys.push(KeySpec {
                    name: k.clone(),
                    kind: KeyKind::LowDim,
                    shape: vec![*d],
                });
            }
            roles.push((f.name.clone(), Role::LowDim(slices)));
        } else {
            skipped.push((
                f.name.clone(),
                format!(
                    "dtype {}: not an observation, condition or image feature",
                    f.dtype
                ),
            ));
        }
    }
    let schema = Schema::new(keys)?;

    // Frames, in file order, grouped by episode.
    let mut files: Vec<PathBuf> = Vec::new();
    let data = src.join("data");
    let chunks = std::fs::read_dir(&data).map_err(|e| DatasetError::io(&data, e))?;
    for c in chunks.flatten() {
        if let Ok(fs) = std::fs::read_dir(c.path()) {
            files.extend(
                fs.flatten()
                    .map(|f| f.path())
                    .filter(|p| p.extension().is_some_and(|e| e == "parquet")),
            );
        }
    }
    files.sort();
    if files.is_empty() {
        return Err(DatasetError::MissingArray {
            array: "data/chunk-*/file-*.parquet".into(),
        });
    }
    let (metas, tasks) = read_episode_metas(src)?;

    let mut store = EpisodeStore::create(dst, schema.clone())?;
    let mut episodes = 0usize;
    let mut frames = 0usize;
    // The episode being gathered: its index and per-key values.
    let mut current: Option<Gathered> = None;
    let mut finish = |cur: Option<Gathered>, store: &mut EpisodeStore| -> Result<()> {
        let Some((index, mut f, mut u, len)) = cur else {
            return Ok(());
        };
        let mut arrays = BTreeMap::new();
        for k in schema.keys() {
            let mut shape = vec![len];
            shape.extend(&k.shape);
            let what = format!("episode {index}, key `{}`", k.name);
            let a = if k.kind == KeyKind::Image {
                ArrayData::U8(
                    ArrayD::from_shape_vec(IxDyn(&shape), u.remove(&k.name).unwrap_or_default())
                        .map_err(|e| bad(&what, e.to_string()))?,
                )
            } else {
                ArrayData::F32(
                    ArrayD::from_shape_vec(IxDyn(&shape), f.remove(&k.name).unwrap_or_default())
                        .map_err(|e| bad(&what, e.to_string()))?,
                )
            };
            arrays.insert(k.name.clone(), a);
        }
        let meta = metas.get(&index).cloned().unwrap_or_else(|| EpisodeMeta {
            seed: index as u64,
            expert: spec.expert.clone(),
            expert_config: json!({
                "format": "LeRobotDataset v3",
                "source": src.display().to_string(),
                "tasks": tasks.get(&index).cloned().unwrap_or_default(),
            }),
            success: true,
            extra: json!({"source_episode": index}),
        });
        store.append_episode(&Episode::new(&schema, arrays, meta)?)?;
        episodes += 1;
        frames += len;
        Ok(())
    };
    for file in &files {
        for b in read_parquet(file)? {
            let ep_col = column(&b, "episode_index", file)?;
            let ep = ep_col
                .as_any()
                .downcast_ref::<Int64Array>()
                .ok_or_else(|| DatasetError::ArrayDtype {
                    array: "episode_index".into(),
                    expected: "int64".into(),
                    found: format!("{:?}", ep_col.data_type()),
                })?
                .values()
                .to_vec();
            let mut f32s: BTreeMap<String, (Vec<f32>, usize)> = BTreeMap::new();
            let mut pngs: BTreeMap<String, (Vec<Vec<u8>>, &KeySpec)> = BTreeMap::new();
            for (feature, role) in &roles {
                let col = column(&b, feature, file)?;
                let dim = by_name[feature.as_str()]
                    .shape
                    .iter()
                    .product::<usize>()
                    .max(1);
                match role {
                    Role::Image(key) => {
                        let spec = schema.require(key)?;
                        pngs.insert(key.clone(), (png_bytes(col, feature)?, spec));
                    }
                    Role::Action => {
                        f32s.insert("action".into(), (floats(col, dim, feature)?, dim));
                    }
                    Role::Condition(key) => {
                        f32s.insert(key.clone(), (floats(col, dim, feature)?, dim));
                    }
                    Role::LowDim(slices) => {
                        let all = floats(col, dim, feature)?;
                        for (key, off, d) in slices {
                            let v: Vec<f32> = all
                                .chunks_exact(dim)
                                .flat_map(|row| row[*off..off + d].iter().copied())
                                .collect();
                            f32s.insert(key.clone(), (v, *d));
                        }
                    }
                }
            }
            for (row, &e) in ep.iter().enumerate() {
                if current.as_ref().map(|c| c.0) != Some(e) {
                    finish(current.take(), &mut store)?;
                    current = Some((e, BTreeMap::new(), BTreeMap::new(), 0));
                }
                let cur = current.as_mut().expect("set above");
                for (key, (v, d)) in &f32s {
                    cur.1
                        .entry(key.clone())
                        .or_default()
                        .extend_from_slice(&v[row * d..(row + 1) * d]);
                }
                for (key, (frames, spec)) in &pngs {
                    let what = format!("episode {e}, image `{key}`");
                    let (rgb, shape) = decode_png(&frames[row], &what)?;
                    if shape[..] != spec.shape[..] {
                        return Err(DatasetError::WrongShape {
                            key: what,
                            expected: spec.shape.clone(),
                            found: shape.to_vec(),
                        });
                    }
                    cur.2.entry(key.clone()).or_default().extend(rgb);
                }
                cur.3 += 1;
            }
        }
    }
    finish(current.take(), &mut store)?;
    Ok(LeRobotReport {
        episodes,
        frames,
        data_files: files.len(),
        features: schema
            .keys()
            .iter()
            .map(|k| (k.name.clone(), k.shape.clone()))
            .collect(),
        skipped,
    })
}

/// The olx metadata of each episode, when the episode rows carry it (`olx/meta`), and each
/// episode's task strings.
type EpisodeInfo = (BTreeMap<i64, EpisodeMeta>, BTreeMap<i64, Vec<String>>);

fn read_episode_metas(src: &Path) -> Result<EpisodeInfo> {
    let mut out = BTreeMap::new();
    let mut tasks = BTreeMap::new();
    let dir = src.join("meta/episodes");
    let Ok(chunks) = std::fs::read_dir(&dir) else {
        return Ok((out, tasks));
    };
    let mut files: Vec<PathBuf> = Vec::new();
    for c in chunks.flatten() {
        if let Ok(fs) = std::fs::read_dir(c.path()) {
            files.extend(fs.flatten().map(|f| f.path()));
        }
    }
    files.sort();
    for file in files {
        for b in read_parquet(&file)? {
            let Some(idx) = b.column_by_name("episode_index") else {
                continue;
            };
            if let (Some(i), Some(t)) = (
                idx.as_any().downcast_ref::<Int64Array>(),
                b.column_by_name("tasks")
                    .and_then(|t| t.as_any().downcast_ref::<ListArray>()),
            ) {
                for row in 0..b.num_rows() {
                    if let Some(v) = strings(t.value(row).as_ref()) {
                        tasks.insert(i.value(row), v);
                    }
                }
            }
            let Some(meta) = b.column_by_name(OLX_META) else {
                continue;
            };
            let (Some(idx), Some(meta)) = (
                idx.as_any().downcast_ref::<Int64Array>(),
                meta.as_any().downcast_ref::<StringArray>(),
            ) else {
                continue;
            };
            for i in 0..b.num_rows() {
                let m: EpisodeMeta = serde_json::from_str(meta.value(i)).map_err(|e| {
                    bad(
                        &file.display().to_string(),
                        format!("{OLX_META} of row {i}: {e}"),
                    )
                })?;
                out.insert(idx.value(i), m);
            }
        }
    }
    Ok((out, tasks))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn state_names_split_into_their_keys_only_when_they_all_follow_the_pattern() {
        let n = |v: &[&str]| v.iter().map(|s| s.to_string()).collect::<Vec<_>>();
        assert_eq!(
            split_names(&n(&["agent_pos.0", "agent_pos.1", "block.0"])),
            Some(vec![("agent_pos".into(), 2), ("block".into(), 1)])
        );
        assert_eq!(split_names(&n(&["x", "y"])), None);
        assert_eq!(split_names(&n(&["a.0", "a.2"])), None);
        assert_eq!(split_names(&n(&["a.0", "b.0", "a.0"])), None);
        assert_eq!(split_names(&n(&["a.1"])), None);
    }

    #[test]
    fn pngs_round_trip() {
        let pixels: Vec<u8> = (0..4 * 5 * 3).map(|i| (i * 7) as u8).collect();
        let png = encode_png(&pixels, 4, 5);
        let (back, shape) = decode_png(&png, "t").unwrap();
        assert_eq!(shape, [4, 5, 3]);
        assert_eq!(back, pixels);
        assert!(decode_png(b"not a png", "frame").is_err());
    }
}
