//! Episode stores on disk: round trips, appends, crash recovery and every validation error.

use std::fs;
use std::path::Path;

use olx_core::dataset::store::InterruptAt;
use olx_core::dataset::{
    Compression, DatasetError, Episode, EpisodeMeta, EpisodeStore, ReplayBuffer, Schema,
    StoreOptions,
};
use serde_json::json;

fn schema() -> Schema {
    Schema::builder()
        .low_dim("agent_pos", 3)
        .image("front", 6, 5)
        .image("wrist", 4, 4)
        .condition("subtask", 4)
        .action("action", 2)
        .build()
        .unwrap()
}

/// An episode whose every value encodes (episode id, step, element), so misplaced rows show.
fn episode(schema: &Schema, id: usize, len: usize) -> Episode {
    let mut b = Episode::builder(schema);
    for t in 0..len {
        let base = (id * 1000 + t) as f32;
        b.push_f32("agent_pos", &[base, base + 0.25, -base])
            .unwrap();
        let front: Vec<u8> = (0..6 * 5 * 3)
            .map(|i| ((id * 31 + t * 7 + i) % 256) as u8)
            .collect();
        b.push_u8("front", &front).unwrap();
        let wrist: Vec<u8> = (0..4 * 4 * 3)
            .map(|i| ((id * 17 + t * 3 + 2 * i) % 256) as u8)
            .collect();
        b.push_u8("wrist", &wrist).unwrap();
        let mut onehot = [0.0; 4];
        onehot[(id + t / 2) % 4] = 1.0;
        b.push_f32("subtask", &onehot).unwrap();
        b.push_f32("action", &[base * 0.5, -0.5 * base]).unwrap();
    }
    b.meta(EpisodeMeta {
        seed: 1_000_000_007 + id as u64,
        expert: "markovian_fsm".into(),
        expert_config: json!({"noise": 0.01 * id as f64, "gains": [1.0, 2.0]}),
        success: id % 2 == 0,
        extra: json!({"failure_mode": null, "id": id}),
    })
    .build()
    .unwrap()
}

fn small_chunks() -> StoreOptions {
    // Chunks smaller than an episode so appends cross chunk boundaries.
    StoreOptions {
        low_dim_chunk_bytes: 40,
        image_chunk_bytes: 3 * 6 * 5 * 3, // 3 front frames, 5 wrist frames
        ..StoreOptions::default()
    }
}

#[test]
fn round_trip_write_open_identical() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("demo.zarr");
    let s = schema();
    let eps: Vec<Episode> = [5, 1, 7]
        .iter()
        .enumerate()
        .map(|(i, &n)| episode(&s, i, n))
        .collect();
    let mut store = EpisodeStore::create_with(&path, s.clone(), small_chunks()).unwrap();
    for (i, ep) in eps.iter().enumerate() {
        assert_eq!(store.append_episode(ep).unwrap(), i);
    }
    drop(store);

    let store = EpisodeStore::open(&path).unwrap();
    assert_eq!(store.schema(), &s);
    assert_eq!(store.n_episodes(), 3);
    assert_eq!(store.n_steps(), 13);
    assert_eq!(store.episode_ends(), &[5, 6, 13]);
    for (i, ep) in eps.iter().enumerate() {
        assert_eq!(&store.episode(i).unwrap(), ep, "episode {i}");
    }
    let buf = store.load().unwrap();
    assert_eq!(buf, ReplayBuffer::from_episodes(s, &eps).unwrap());
    assert_eq!(buf.metas()[2].expert_config["gains"], json!([1.0, 2.0]));
    assert_eq!(store.content_hash().unwrap(), buf.content_hash());

    // The layout Python readers rely on.
    let zarray: serde_json::Value =
        serde_json::from_slice(&fs::read(path.join("data/front/.zarray")).unwrap()).unwrap();
    assert_eq!(zarray["zarr_format"], 2);
    assert_eq!(zarray["dtype"], "|u1");
    assert_eq!(zarray["shape"], json!([13, 6, 5, 3]));
    assert_eq!(zarray["chunks"], json!([3, 6, 5, 3]));
    assert_eq!(zarray["compressor"]["cname"], "lz4");
    let ends: serde_json::Value =
        serde_json::from_slice(&fs::read(path.join("meta/episode_ends/.zarray")).unwrap()).unwrap();
    assert_eq!(ends["dtype"], "<i8");
    let rec: serde_json::Value =
        serde_json::from_slice(&fs::read(path.join("meta/episodes/000002.json")).unwrap()).unwrap();
    assert_eq!(
        (
            rec["start"].clone(),
            rec["end"].clone(),
            rec["length"].clone()
        ),
        (json!(6), json!(13), json!(7))
    );
    assert_eq!(rec["seed"], 1_000_000_009u64);

    // For the Python interop check: `OLX_DATASET_DUMP=/tmp/x cargo test ...` keeps a copy
    // for `python scripts/check_zarr.py /tmp/x/demo.zarr`.
    if let Ok(dump) = std::env::var("OLX_DATASET_DUMP") {
        copy_dir(&path, &Path::new(&dump).join("demo.zarr"));
    }
}

fn copy_dir(from: &Path, to: &Path) {
    fs::create_dir_all(to).unwrap();
    for entry in fs::read_dir(from).unwrap() {
        let entry = entry.unwrap();
        let dst = to.join(entry.file_name());
        if entry.file_type().unwrap().is_dir() {
            copy_dir(&entry.path(), &dst);
        } else {
            fs::copy(entry.path(), dst).unwrap();
        }
    }
}

#[test]
fn append_to_reopened_store_and_compressions() {
    for compression in [
        Compression::BloscLz4 { clevel: 5 },
        Compression::BloscZstd { clevel: 3 },
        Compression::None,
    ] {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("s.zarr");
        let s = schema();
        let opts = StoreOptions {
            compression,
            ..small_chunks()
        };
        let mut store = EpisodeStore::create_with(&path, s.clone(), opts).unwrap();
        store.append_episode(&episode(&s, 0, 4)).unwrap();
        drop(store);
        let mut store = EpisodeStore::open(&path).unwrap();
        // The fsync path must write the same bytes.
        store.set_durable(compression == Compression::None);
        store.append_episode(&episode(&s, 1, 3)).unwrap();
        store.append_episode(&episode(&s, 2, 2)).unwrap();
        assert_eq!(store.episode_ends(), &[4, 7, 9]);
        let reopened = EpisodeStore::open(&path).unwrap();
        for i in 0..3 {
            assert_eq!(
                reopened.episode(i).unwrap(),
                episode(&s, i, [4, 3, 2][i]),
                "{compression:?}"
            );
        }
    }
}

#[test]
fn crash_before_commit_keeps_committed_episodes() {
    for stop in [
        InterruptAt::AfterRows,
        InterruptAt::AfterRecord,
        InterruptAt::AfterEndsChunk,
    ] {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("s.zarr");
        let s = schema();
        let mut store = EpisodeStore::create_with(&path, s.clone(), small_chunks()).unwrap();
        store.append_episode(&episode(&s, 0, 5)).unwrap();
        store.append_episode(&episode(&s, 1, 4)).unwrap();
        // A long uncommitted episode: its rows land past episode_ends[-1].
        store
            .append_episode_interrupted(&episode(&s, 9, 8), stop)
            .unwrap();
        drop(store);

        let zarray: serde_json::Value =
            serde_json::from_slice(&fs::read(path.join("data/action/.zarray")).unwrap()).unwrap();
        assert_eq!(zarray["shape"][0], 17, "rows were written ({stop:?})");

        let mut store = EpisodeStore::open(&path).unwrap();
        assert_eq!(store.n_episodes(), 2, "{stop:?}");
        assert_eq!(store.n_steps(), 9);
        assert_eq!(store.episode(1).unwrap(), episode(&s, 1, 4));
        assert_eq!(store.load().unwrap().n_steps(), 9);

        // A later, shorter append overwrites the orphan rows and trims the arrays.
        store.append_episode(&episode(&s, 2, 3)).unwrap();
        drop(store);
        let store = EpisodeStore::open(&path).unwrap();
        assert_eq!(store.episode_ends(), &[5, 9, 12]);
        let expected: Vec<Episode> = vec![episode(&s, 0, 5), episode(&s, 1, 4), episode(&s, 2, 3)];
        assert_eq!(
            store.load().unwrap(),
            ReplayBuffer::from_episodes(s.clone(), &expected).unwrap()
        );
        let zarray: serde_json::Value =
            serde_json::from_slice(&fs::read(path.join("data/front/.zarray")).unwrap()).unwrap();
        assert_eq!(zarray["shape"][0], 12);
    }
}

#[test]
fn repair_trims_uncommitted_rows_and_records() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("s.zarr");
    let s = schema();
    let mut store = EpisodeStore::create_with(&path, s.clone(), small_chunks()).unwrap();
    store.append_episode(&episode(&s, 0, 5)).unwrap();
    store
        .append_episode_interrupted(&episode(&s, 1, 6), InterruptAt::AfterEndsChunk)
        .unwrap();
    drop(store);
    assert!(path.join("meta/episodes/000001.json").exists());
    let mut store = EpisodeStore::open(&path).unwrap();
    store.repair().unwrap();
    assert!(!path.join("meta/episodes/000001.json").exists());
    for key in ["agent_pos", "front", "wrist", "subtask", "action"] {
        let zarray: serde_json::Value =
            serde_json::from_slice(&fs::read(path.join(format!("data/{key}/.zarray"))).unwrap())
                .unwrap();
        assert_eq!(zarray["shape"][0], 5, "{key}");
    }
    assert_eq!(EpisodeStore::open(&path).unwrap().n_episodes(), 1);
}

fn committed_store(path: &Path, compression: Compression) -> Schema {
    let s = schema();
    let opts = StoreOptions {
        compression,
        ..small_chunks()
    };
    let mut store = EpisodeStore::create_with(path, s.clone(), opts).unwrap();
    store.append_episode(&episode(&s, 0, 3)).unwrap();
    store.append_episode(&episode(&s, 1, 2)).unwrap();
    s
}

fn edit_json(path: &Path, f: impl FnOnce(&mut serde_json::Value)) {
    let mut v: serde_json::Value = serde_json::from_slice(&fs::read(path).unwrap()).unwrap();
    f(&mut v);
    fs::write(path, serde_json::to_vec(&v).unwrap()).unwrap();
}

#[test]
fn open_rejects_wrong_dtype() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("s.zarr");
    committed_store(&path, Compression::None);
    edit_json(&path.join("data/action/.zarray"), |v| {
        v["dtype"] = json!("<f8")
    });
    let err = EpisodeStore::open(&path).unwrap_err();
    assert!(
        matches!(&err, DatasetError::ArrayDtype { array, expected, found }
            if array == "data/action" && expected == "<f4" && found == "<f8"),
        "{err}"
    );
    assert_eq!(
        err.to_string(),
        "array `data/action` has dtype `<f8`, expected `<f4`"
    );
}

#[test]
fn open_rejects_wrong_trailing_shape() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("s.zarr");
    committed_store(&path, Compression::None);
    edit_json(&path.join("data/front/.zarray"), |v| {
        v["shape"] = json!([5, 6, 6, 3]);
    });
    let err = EpisodeStore::open(&path).unwrap_err();
    assert!(
        matches!(&err, DatasetError::ArrayShape { array, expected, found }
            if array == "data/front" && expected == &[6, 5, 3] && found == &[5, 6, 6, 3]),
        "{err}"
    );
    assert!(err.to_string().contains("data/front"), "{err}");
}

#[test]
fn open_rejects_missing_array() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("s.zarr");
    committed_store(&path, Compression::None);
    fs::remove_dir_all(path.join("data/wrist")).unwrap();
    let err = EpisodeStore::open(&path).unwrap_err();
    assert!(
        matches!(&err, DatasetError::MissingArray { array } if array == "data/wrist"),
        "{err}"
    );
    assert_eq!(err.to_string(), "store is missing array `data/wrist`");

    fs::remove_dir_all(path.join("meta/episode_ends")).unwrap();
    fs::create_dir_all(path.join("data/wrist")).unwrap();
    let err = EpisodeStore::open(&path).unwrap_err();
    assert!(matches!(&err, DatasetError::MissingArray { .. }), "{err}");
}

/// Overwrites the raw (uncompressed) episode_ends chunk.
fn write_raw_ends(path: &Path, ends: &[i64]) {
    let chunk = path.join("meta/episode_ends/0");
    let mut bytes = fs::read(&chunk).unwrap();
    for (i, e) in ends.iter().enumerate() {
        bytes[8 * i..8 * i + 8].copy_from_slice(&e.to_le_bytes());
    }
    fs::write(&chunk, bytes).unwrap();
}

#[test]
fn open_rejects_bad_episode_ends() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("s.zarr");
    committed_store(&path, Compression::None);
    write_raw_ends(&path, &[3, 3]);
    let err = EpisodeStore::open(&path).unwrap_err();
    assert!(
        matches!(
            err,
            DatasetError::EpisodeEndsNotIncreasing {
                index: 1,
                previous: 3,
                value: 3
            }
        ),
        "{err}"
    );
    assert!(err.to_string().contains("not strictly increasing"), "{err}");

    write_raw_ends(&path, &[3, 9]);
    let err = EpisodeStore::open(&path).unwrap_err();
    assert!(
        matches!(
            &err,
            DatasetError::EpisodeEndsPastData { end: 9, len: 5, .. }
        ),
        "{err}"
    );
    assert!(err.to_string().contains("past the length 5"), "{err}");
}

#[test]
fn open_rejects_inconsistent_episode_record() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("s.zarr");
    committed_store(&path, Compression::None);
    edit_json(&path.join("meta/episodes/000001.json"), |v| {
        v["length"] = json!(7)
    });
    let err = EpisodeStore::open(&path).unwrap_err();
    assert!(
        matches!(&err, DatasetError::BadMetadata { file, .. } if file == "meta/episodes/000001.json"),
        "{err}"
    );
    fs::remove_file(path.join("meta/episodes/000001.json")).unwrap();
    assert!(matches!(
        EpisodeStore::open(&path),
        Err(DatasetError::BadMetadata { .. })
    ));
}

#[test]
fn load_rejects_nan_written_behind_our_back() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("s.zarr");
    committed_store(&path, Compression::None);
    // action chunks hold 5 rows of 2 f32 (40 bytes); put NaN at row 1, element 1.
    let chunk = path.join("data/action/0.0");
    let mut bytes = fs::read(&chunk).unwrap();
    bytes[12..16].copy_from_slice(&f32::NAN.to_le_bytes());
    fs::write(&chunk, bytes).unwrap();
    let store = EpisodeStore::open(&path).unwrap();
    let err = store.load().unwrap_err();
    assert!(
        matches!(&err, DatasetError::NonFinite { key, step: 1, element: 1, .. } if key == "action"),
        "{err}"
    );
    assert!(matches!(
        store.episode(0),
        Err(DatasetError::NonFinite { step: 1, .. })
    ));
}

#[test]
fn episode_builder_rejects_nan_naming_key_and_step() {
    let s = schema();
    let mut b = Episode::builder(&s);
    b.push_f32("action", &[0.0, 1.0]).unwrap();
    b.push_f32("action", &[0.0, 1.0]).unwrap();
    let err = b.push_f32("action", &[f32::NAN, 1.0]).unwrap_err();
    assert_eq!(
        err.to_string(),
        "key `action` has a non-finite value NaN at step 2 (element 0)"
    );
    // Whole-array path.
    let mut arr = ndarray::Array2::<f32>::zeros((4, 3));
    arr[[3, 2]] = f32::INFINITY;
    let err = b
        .extend_f32("agent_pos", arr.view().into_dyn())
        .unwrap_err();
    assert!(
        matches!(&err, DatasetError::NonFinite { key, step: 3, element: 2, .. } if key == "agent_pos"),
        "{err}"
    );
}

#[test]
fn create_refuses_existing_store_and_open_refuses_non_store() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("s.zarr");
    committed_store(&path, Compression::None);
    assert!(matches!(
        EpisodeStore::create(&path, schema()),
        Err(DatasetError::StoreExists { .. })
    ));
    assert_eq!(EpisodeStore::open(&path).unwrap().n_episodes(), 2);
    assert!(matches!(
        EpisodeStore::open(dir.path().join("nothing")),
        Err(DatasetError::NoStore { .. })
    ));
    let plain = dir.path().join("plain");
    fs::create_dir(&plain).unwrap();
    assert!(matches!(
        EpisodeStore::open(&plain),
        Err(DatasetError::BadMetadata { .. })
    ));
}

#[test]
fn append_rejects_foreign_schema() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("s.zarr");
    let mut store = EpisodeStore::create(&path, schema()).unwrap();
    let other = Schema::builder()
        .low_dim("agent_pos", 3)
        .action("action", 2)
        .build()
        .unwrap();
    let mut b = Episode::builder(&other);
    b.push_f32("agent_pos", &[0.0; 3]).unwrap();
    b.push_f32("action", &[0.0; 2]).unwrap();
    let err = store.append_episode(&b.build().unwrap()).unwrap_err();
    assert!(matches!(err, DatasetError::SchemaMismatch { .. }), "{err}");
    assert_eq!(store.n_episodes(), 0);
    assert_eq!(EpisodeStore::open(&path).unwrap().n_episodes(), 0);
}

#[test]
fn content_hash_detects_any_change() {
    let s = schema();
    let eps: Vec<Episode> = (0..3).map(|i| episode(&s, i, 4)).collect();
    let a = ReplayBuffer::from_episodes(s.clone(), &eps).unwrap();
    let mut changed = eps.clone();
    changed[1] = episode(&s, 7, 4);
    let b = ReplayBuffer::from_episodes(s.clone(), &changed).unwrap();
    assert_ne!(a.content_hash(), b.content_hash());
    // Same rows, different episode boundaries.
    let mut data = a.episode(0).unwrap().into_parts().0;
    for i in 1..3 {
        let (more, _) = a.episode(i).unwrap().into_parts();
        for (k, v) in more {
            let cur = data.remove(&k).unwrap();
            let joined = match (cur, v) {
                (olx_core::dataset::ArrayData::F32(x), olx_core::dataset::ArrayData::F32(y)) => {
                    olx_core::dataset::ArrayData::F32(
                        ndarray::concatenate(ndarray::Axis(0), &[x.view(), y.view()]).unwrap(),
                    )
                }
                (olx_core::dataset::ArrayData::U8(x), olx_core::dataset::ArrayData::U8(y)) => {
                    olx_core::dataset::ArrayData::U8(
                        ndarray::concatenate(ndarray::Axis(0), &[x.view(), y.view()]).unwrap(),
                    )
                }
                _ => unreachable!(),
            };
            data.insert(k, joined);
        }
    }
    let rebound = ReplayBuffer::from_arrays(s.clone(), data.clone(), vec![4, 8, 12], None).unwrap();
    assert_eq!(rebound.content_hash(), a.content_hash());
    let moved = ReplayBuffer::from_arrays(s, data, vec![4, 9, 12], None).unwrap();
    assert_ne!(moved.content_hash(), a.content_hash());
    assert_eq!(a.content_hash().0.len(), 32);
}

proptest::proptest! {
    #![proptest_config(proptest::prelude::ProptestConfig::with_cases(12))]

    /// Any episode lengths and chunk sizes (appends start and end anywhere inside chunks, some
    /// with an interrupted append in between) read back exactly.
    #[test]
    fn store_round_trips_any_lengths_and_chunks(
        lengths in proptest::collection::vec(1usize..9, 1..6),
        low_rows in 1usize..7,
        img_frames in 1usize..5,
        crash_after in proptest::option::of(0usize..5),
    ) {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("p.zarr");
        let s = schema();
        let opts = StoreOptions {
            low_dim_chunk_bytes: low_rows * 8,
            image_chunk_bytes: img_frames * 6 * 5 * 3,
            ..StoreOptions::default()
        };
        let mut store = EpisodeStore::create_with(&path, s.clone(), opts).unwrap();
        let eps: Vec<Episode> = lengths.iter().enumerate().map(|(i, &n)| episode(&s, i, n)).collect();
        for (i, ep) in eps.iter().enumerate() {
            if crash_after == Some(i) {
                store.append_episode_interrupted(&episode(&s, 50, 7), InterruptAt::AfterEndsChunk).unwrap();
                store = EpisodeStore::open(&path).unwrap();
            }
            store.append_episode(ep).unwrap();
        }
        let reopened = EpisodeStore::open(&path).unwrap();
        proptest::prop_assert_eq!(reopened.n_episodes(), eps.len());
        let buf = reopened.load().unwrap();
        proptest::prop_assert_eq!(&buf, &ReplayBuffer::from_episodes(s, &eps).unwrap());
        proptest::prop_assert_eq!(reopened.content_hash().unwrap(), buf.content_hash());
        let last = eps.len() - 1;
        proptest::prop_assert_eq!(&reopened.episode(last).unwrap(), &eps[last]);
    }
}
