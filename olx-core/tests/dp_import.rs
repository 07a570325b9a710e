//! Import of a replay buffer written the way diffusion_policy's `ReplayBuffer` writes one
//! (`tests/data/dp_replay_buffer.zarr`, made by `scripts/make_dp_replay_fixture.py` with
//! zarr 2: Blosc-lz4 chunks of the first episode's length, `meta/episode_ends` grown one
//! chunk per episode), and the round trip back through an olx store, which is itself a
//! replay buffer.

use std::path::{Path, PathBuf};

use olx_core::dataset::{import_replay_buffer, DatasetError, EpisodeStore, KeyKind, ReplayImport};

const LENGTHS: [usize; 3] = [5, 7, 4];

fn fixture() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/dp_replay_buffer.zarr")
}

/// The fixture's float formula: ep · 100 + t + 0.01 · j.
fn float_value(ep: usize, t: usize, j: usize) -> f32 {
    (ep as f64 * 100.0 + t as f64 + 0.01 * j as f64) as f32
}

#[test]
fn a_diffusion_policy_replay_buffer_imports_with_every_value_and_episode() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("imported.zarr");
    let r = import_replay_buffer(&fixture(), &out, &ReplayImport::default()).unwrap();
    assert_eq!((r.episodes, r.steps), (3, 16));
    let kinds: Vec<(&str, KeyKind, Vec<usize>)> = r
        .keys
        .iter()
        .map(|k| (k.name.as_str(), k.kind, k.shape.clone()))
        .collect();
    assert_eq!(
        kinds,
        [
            ("action", KeyKind::Action, vec![2]),
            ("img", KeyKind::Image, vec![4, 4, 3]),
            ("keypoint", KeyKind::LowDim, vec![9, 2]),
            ("state", KeyKind::LowDim, vec![5]),
            ("velocity", KeyKind::LowDim, vec![2]),
        ]
    );
    // The int64 array is named, not guessed.
    assert_eq!(r.skipped.len(), 1);
    assert_eq!(r.skipped[0].0, "n_contacts");
    assert!(r.skipped[0].1.contains("low_dim"), "{:?}", r.skipped);

    let store = EpisodeStore::open(&out).unwrap();
    assert_eq!(store.episode_ends(), [5, 12, 16]);
    for (ep, &n) in LENGTHS.iter().enumerate() {
        let e = store.episode(ep).unwrap();
        assert_eq!(e.len(), n);
        assert_eq!(e.meta().seed, ep as u64);
        assert_eq!(e.meta().expert, "diffusion_policy_replay");
        assert_eq!(e.meta().extra["source_episode"], ep);
        for key in ["action", "state", "keypoint", "velocity"] {
            let a = e.f32(key).unwrap();
            let per = a.len() / n;
            for (i, &v) in a.iter().enumerate() {
                let want = float_value(ep, i / per, i % per);
                assert_eq!(v, want, "{key} episode {ep} element {i}");
            }
        }
        let img = e.u8("img").unwrap();
        for (i, &v) in img.iter().enumerate() {
            let (t, j) = (i / 48, i % 48);
            assert_eq!(
                v as usize,
                (ep * 50 + t * 7 + j) % 256,
                "img episode {ep} element {i}"
            );
        }
    }

    // Named keys: the int64 array imports as f32, the rest is left out and said so.
    let named = dir.path().join("named.zarr");
    let spec = ReplayImport {
        low_dim: Some(vec!["state".into(), "n_contacts".into()]),
        images: Some(vec![]),
        ..ReplayImport::default()
    };
    let r = import_replay_buffer(&fixture(), &named, &spec).unwrap();
    let names: Vec<&str> = r.keys.iter().map(|k| k.name.as_str()).collect();
    assert_eq!(names, ["action", "n_contacts", "state"]);
    let skipped: Vec<&str> = r.skipped.iter().map(|(n, _)| n.as_str()).collect();
    assert_eq!(skipped, ["img", "keypoint", "velocity"]);
    let e = EpisodeStore::open(&named).unwrap().episode(2).unwrap();
    let contacts: Vec<f32> = e.f32("n_contacts").unwrap().iter().copied().collect();
    assert_eq!(contacts, [20.0, 21.0, 22.0, 23.0]);
}

#[test]
fn an_olx_store_round_trips_through_the_replay_buffer_layout() {
    let dir = tempfile::tempdir().unwrap();
    let first = dir.path().join("first.zarr");
    let second = dir.path().join("second.zarr");
    import_replay_buffer(&fixture(), &first, &ReplayImport::default()).unwrap();
    // An olx store is a replay buffer: importing it again gives the same data.
    import_replay_buffer(&first, &second, &ReplayImport::default()).unwrap();
    let (a, b) = (
        EpisodeStore::open(&first).unwrap(),
        EpisodeStore::open(&second).unwrap(),
    );
    assert_eq!(a.schema(), b.schema());
    assert_eq!(a.episode_ends(), b.episode_ends());
    assert_eq!(a.content_hash().unwrap(), b.content_hash().unwrap());
}

#[test]
fn bad_buffers_and_destinations_are_named() {
    let dir = tempfile::tempdir().unwrap();
    let out = |name: &str| dir.path().join(name);
    let missing = ReplayImport {
        action: "actions".into(),
        ..ReplayImport::default()
    };
    let e = import_replay_buffer(&fixture(), &out("a.zarr"), &missing).unwrap_err();
    assert!(matches!(e, DatasetError::MissingArray { .. }), "{e}");
    assert!(e.to_string().contains("data/actions"), "{e}");
    let bad_image = ReplayImport {
        images: Some(vec!["state".into()]),
        ..ReplayImport::default()
    };
    let e = import_replay_buffer(&fixture(), &out("b.zarr"), &bad_image).unwrap_err();
    assert!(e.to_string().contains("data/state"), "{e}");
    let e = import_replay_buffer(&out("none.zarr"), &out("c.zarr"), &ReplayImport::default())
        .unwrap_err();
    assert!(matches!(e, DatasetError::NoStore { .. }), "{e}");

    // Episode ends past the data: a copy of the fixture with a shortened action array.
    let broken = out("broken.zarr");
    copy_dir(&fixture(), &broken);
    let zarray = broken.join("data/action/.zarray");
    let text = std::fs::read_to_string(&zarray).unwrap();
    let mut header: serde_json::Value = serde_json::from_str(&text).unwrap();
    header["shape"] = serde_json::json!([10, 2]);
    std::fs::write(&zarray, header.to_string()).unwrap();
    let e = import_replay_buffer(&broken, &out("d.zarr"), &ReplayImport::default()).unwrap_err();
    assert!(matches!(e, DatasetError::EpisodeEndsPastData { .. }), "{e}");
    assert!(e.to_string().contains("data/action"), "{e}");

    // An existing store is not overwritten.
    let first = out("e.zarr");
    import_replay_buffer(&fixture(), &first, &ReplayImport::default()).unwrap();
    let e = import_replay_buffer(&fixture(), &first, &ReplayImport::default()).unwrap_err();
    assert!(matches!(e, DatasetError::StoreExists { .. }), "{e}");
    assert_eq!(EpisodeStore::open(&first).unwrap().n_episodes(), 3);
}

fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for entry in std::fs::read_dir(from).unwrap() {
        let entry = entry.unwrap();
        let target = to.join(entry.file_name());
        if entry.file_type().unwrap().is_dir() {
            copy_dir(&entry.path(), &target);
        } else {
            std::fs::copy(entry.path(), target).unwrap();
        }
    }
}
