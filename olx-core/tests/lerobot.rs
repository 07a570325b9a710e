//! LeRobotDataset v3.0 interchange: a dataset written by LeRobot itself
//! (`tests/data/lerobot_v3`, made by `scripts/make_lerobot_fixture.py` with lerobot 0.4's
//! `LeRobotDataset.create`/`add_frame`/`save_episode`, images embedded as PNG) imports with
//! every value, and an olx store exported and imported again comes back unchanged.

use std::collections::BTreeMap;
use std::fs::File;
use std::path::{Path, PathBuf};

use arrow_array::{Array, Int64Array, RecordBatch};
use ndarray::{ArrayD, IxDyn};
use olx_core::dataset::{
    export_lerobot, import_lerobot, ArrayData, DatasetError, Episode, EpisodeMeta, EpisodeStore,
    KeyKind, LeRobotExport, LeRobotImport, Schema,
};
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;
use serde_json::{json, Value};

fn fixture() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/lerobot_v3")
}

fn read_parquet(path: &Path) -> Vec<RecordBatch> {
    ParquetRecordBatchReaderBuilder::try_new(File::open(path).unwrap())
        .unwrap()
        .build()
        .unwrap()
        .map(|b| b.unwrap())
        .collect()
}

fn floats(v: &Value) -> Vec<f32> {
    fn walk(v: &Value, out: &mut Vec<f32>) {
        match v {
            Value::Array(a) => a.iter().for_each(|x| walk(x, out)),
            Value::Number(n) => out.push(n.as_f64().unwrap() as f32),
            Value::Bool(b) => out.push(*b as u8 as f32),
            other => panic!("not a number: {other}"),
        }
    }
    let mut out = Vec::new();
    walk(v, &mut out);
    out
}

#[test]
fn a_dataset_written_by_lerobot_imports_with_every_value() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("imported.zarr");
    let r = import_lerobot(&fixture(), &out, &LeRobotImport::default()).unwrap();
    assert_eq!((r.episodes, r.frames, r.data_files), (3, 12, 1));
    let store = EpisodeStore::open(&out).unwrap();
    let kinds: BTreeMap<String, (KeyKind, Vec<usize>)> = store
        .schema()
        .keys()
        .iter()
        .map(|k| (k.name.clone(), (k.kind, k.shape.clone())))
        .collect();
    // `x, y, theta` are not olx's `key.i` names: the state stays one key.
    let want: BTreeMap<String, (KeyKind, Vec<usize>)> = [
        ("action", (KeyKind::Action, vec![2])),
        ("state", (KeyKind::LowDim, vec![3])),
        ("environment_state", (KeyKind::LowDim, vec![2])),
        ("top", (KeyKind::Image, vec![6, 8, 3])),
    ]
    .into_iter()
    .map(|(k, v)| (k.to_string(), v))
    .collect();
    assert_eq!(kinds, want);
    assert_eq!(r.skipped.len(), 1, "{:?}", r.skipped);
    assert_eq!(r.skipped[0].0, "next.reward");

    let expected: Value =
        serde_json::from_slice(&std::fs::read(fixture().join("expected.json")).unwrap()).unwrap();
    assert_eq!(expected["codebase_version"], "v3.0");
    let episodes = expected["episodes"].as_array().unwrap();
    assert_eq!(store.n_episodes(), episodes.len());
    for (i, want) in episodes.iter().enumerate() {
        let e = store.episode(i).unwrap();
        let frames = want["frames"].as_array().unwrap();
        assert_eq!(e.len(), frames.len());
        assert_eq!(e.meta().seed, i as u64);
        assert_eq!(e.meta().expert, "lerobot");
        assert_eq!(e.meta().expert_config["tasks"], json!([want["task"]]));
        for (key, feature) in [
            ("state", "observation.state"),
            ("environment_state", "observation.environment_state"),
            ("action", "action"),
        ] {
            let got: Vec<f32> = e.f32(key).unwrap().iter().copied().collect();
            let want: Vec<f32> = frames.iter().flat_map(|f| floats(&f[feature])).collect();
            assert_eq!(got, want, "episode {i}, {key}");
        }
        let got: Vec<u8> = e.u8("top").unwrap().iter().copied().collect();
        let want: Vec<u8> = frames
            .iter()
            .flat_map(|f| floats(&f["observation.images.top"]))
            .map(|v| v as u8)
            .collect();
        assert_eq!(got, want, "episode {i}, image");
    }

    // Named features only; a feature the dataset lacks is named in the error.
    let only = LeRobotImport {
        features: Some(vec!["observation.state".into()]),
        ..LeRobotImport::default()
    };
    let r = import_lerobot(&fixture(), &dir.path().join("state.zarr"), &only).unwrap();
    assert_eq!(r.features.len(), 2, "{:?}", r.features);
    let bad = LeRobotImport {
        features: Some(vec!["observation.velocity".into()]),
        ..LeRobotImport::default()
    };
    let e = import_lerobot(&fixture(), &dir.path().join("bad.zarr"), &bad).unwrap_err();
    assert!(e.to_string().contains("observation.velocity"), "{e}");
}

/// A store with every kind of key: two low-dim keys, an image, a condition and the action.
fn make_store(path: &Path) -> EpisodeStore {
    let schema = Schema::builder()
        .low_dim("agent_pos", 2)
        .low_dim("block", 3)
        .image("cam", 4, 5)
        .condition("plan", 2)
        .action("action", 2)
        .build()
        .unwrap();
    let mut store = EpisodeStore::create(path, schema.clone()).unwrap();
    for (ep, len) in [3usize, 5, 2].into_iter().enumerate() {
        let f = |dim: usize, k: f32| {
            let v: Vec<f32> = (0..len * dim)
                .map(|i| ep as f32 * 10.0 + k + i as f32 * 0.25)
                .collect();
            ArrayData::F32(ArrayD::from_shape_vec(IxDyn(&[len, dim]), v).unwrap())
        };
        let img: Vec<u8> = (0..len * 4 * 5 * 3)
            .map(|i| (i * 7 + ep * 3) as u8)
            .collect();
        let arrays = [
            ("agent_pos".to_string(), f(2, 0.0)),
            ("block".to_string(), f(3, 1.0)),
            (
                "cam".to_string(),
                ArrayData::U8(ArrayD::from_shape_vec(IxDyn(&[len, 4, 5, 3]), img).unwrap()),
            ),
            ("plan".to_string(), f(2, 2.0)),
            ("action".to_string(), f(2, 3.0)),
        ]
        .into_iter()
        .collect();
        let meta = EpisodeMeta {
            seed: 40 + ep as u64,
            expert: "markovian".into(),
            expert_config: json!({"gain": ep}),
            success: ep != 1,
            extra: json!({"attempt": ep}),
        };
        store
            .append_episode(&Episode::new(&schema, arrays, meta).unwrap())
            .unwrap();
    }
    store
}

#[test]
fn an_olx_store_exported_to_lerobot_imports_back_unchanged() {
    let dir = tempfile::tempdir().unwrap();
    let store = make_store(&dir.path().join("demos.zarr"));
    let out = dir.path().join("lerobot");
    let opts = LeRobotExport {
        task: "push the T".into(),
        ..LeRobotExport::default()
    };
    let r = export_lerobot(store.path(), &out, &opts).unwrap();
    assert_eq!((r.episodes, r.frames, r.data_files), (3, 10, 1));

    let info: Value =
        serde_json::from_slice(&std::fs::read(out.join("meta/info.json")).unwrap()).unwrap();
    assert_eq!(info["codebase_version"], "v3.0");
    assert_eq!(info["total_episodes"], 3);
    assert_eq!(info["total_frames"], 10);
    assert_eq!(info["fps"], 10);
    let f = &info["features"];
    assert_eq!(f["observation.state"]["shape"], json!([5]));
    assert_eq!(
        f["observation.state"]["names"],
        json!([
            "agent_pos.0",
            "agent_pos.1",
            "block.0",
            "block.1",
            "block.2"
        ])
    );
    assert_eq!(f["observation.images.cam"]["dtype"], "image");
    assert_eq!(f["observation.images.cam"]["shape"], json!([4, 5, 3]));
    assert_eq!(f["condition.plan"]["shape"], json!([2]));
    assert_eq!(f["index"]["dtype"], "int64");
    let stats: Value =
        serde_json::from_slice(&std::fs::read(out.join("meta/stats.json")).unwrap()).unwrap();
    assert_eq!(stats["action"]["count"], json!([10]));
    assert_eq!(stats["action"]["min"][0], 3.0);
    assert_eq!(
        stats["observation.images.cam"]["mean"]
            .as_array()
            .unwrap()
            .len(),
        3
    );

    // The frames: global index, per-episode frame index and timestamps at 10 fps.
    let data = read_parquet(&out.join("data/chunk-000/file-000.parquet"));
    let col = |name: &str| -> Vec<i64> {
        data.iter()
            .flat_map(|b| {
                b.column_by_name(name)
                    .unwrap()
                    .as_any()
                    .downcast_ref::<Int64Array>()
                    .unwrap()
                    .values()
                    .to_vec()
            })
            .collect()
    };
    assert_eq!(col("index"), (0..10).collect::<Vec<_>>());
    assert_eq!(col("frame_index"), [0, 1, 2, 0, 1, 2, 3, 4, 0, 1]);
    assert_eq!(col("episode_index"), [0, 0, 0, 1, 1, 1, 1, 1, 2, 2]);
    // The episode rows: each episode's row range, and the task table as pandas writes it.
    let eps = read_parquet(&out.join("meta/episodes/chunk-000/file-000.parquet"));
    let from = eps[0].column_by_name("dataset_from_index").unwrap();
    let from = from.as_any().downcast_ref::<Int64Array>().unwrap();
    assert_eq!(from.values().to_vec(), [0, 3, 8]);
    let tasks = read_parquet(&out.join("meta/tasks.parquet"));
    let names = tasks[0].column_by_name("__index_level_0__").unwrap();
    assert_eq!(names.len(), 1);

    // Back into a store: the same keys, arrays and metadata.
    let back = dir.path().join("back.zarr");
    let r = import_lerobot(&out, &back, &LeRobotImport::default()).unwrap();
    assert!(r.skipped.is_empty(), "{:?}", r.skipped);
    let again = EpisodeStore::open(&back).unwrap();
    assert_eq!(again.schema(), store.schema());
    for i in 0..store.n_episodes() {
        assert_eq!(
            again.episode(i).unwrap(),
            store.episode(i).unwrap(),
            "episode {i}"
        );
    }
    assert_eq!(again.content_hash().unwrap(), store.content_hash().unwrap());

    // Small data files: a new one after each episode; the import reads them all in order.
    let split = dir.path().join("split");
    let small = LeRobotExport {
        data_file_size_mb: 1e-6,
        ..opts.clone()
    };
    let r = export_lerobot(store.path(), &split, &small).unwrap();
    assert_eq!(r.data_files, 3);
    assert!(split.join("data/chunk-000/file-002.parquet").is_file());
    let back2 = dir.path().join("back2.zarr");
    import_lerobot(&split, &back2, &LeRobotImport::default()).unwrap();
    let again = EpisodeStore::open(&back2).unwrap();
    assert_eq!(again.content_hash().unwrap(), store.content_hash().unwrap());

    // An existing destination is refused, and nothing of it is touched.
    let e = export_lerobot(store.path(), &out, &opts).unwrap_err();
    assert!(matches!(e, DatasetError::StoreExists { .. }), "{e}");
    assert!(out.join("meta/info.json").is_file());
}

#[test]
fn bad_datasets_are_named() {
    let dir = tempfile::tempdir().unwrap();
    // A v2.1 dataset: its codebase version is named.
    let old = dir.path().join("old");
    std::fs::create_dir_all(old.join("meta")).unwrap();
    std::fs::write(
        old.join("meta/info.json"),
        r#"{"codebase_version": "v2.1", "features": {}}"#,
    )
    .unwrap();
    let e =
        import_lerobot(&old, &dir.path().join("a.zarr"), &LeRobotImport::default()).unwrap_err();
    assert!(e.to_string().contains("v2.1"), "{e}");
    // No info.json at all.
    let e = import_lerobot(
        dir.path(),
        &dir.path().join("b.zarr"),
        &LeRobotImport::default(),
    )
    .unwrap_err();
    assert!(e.to_string().contains("info.json"), "{e}");
    // A missing action feature.
    let spec = LeRobotImport {
        action: "action.joints".into(),
        ..LeRobotImport::default()
    };
    let e = import_lerobot(&fixture(), &dir.path().join("c.zarr"), &spec).unwrap_err();
    assert!(e.to_string().contains("action.joints"), "{e}");
    // Exporting what is not a store.
    let e = export_lerobot(
        &dir.path().join("none.zarr"),
        &dir.path().join("x"),
        &LeRobotExport::default(),
    )
    .unwrap_err();
    assert!(matches!(e, DatasetError::NoStore { .. }), "{e}");
    assert!(!dir.path().join("x").exists());
}
