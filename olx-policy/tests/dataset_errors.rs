//! Dataset failures reach the trainer as `PolicyError::Dataset` / `PolicyError::Source` with
//! the original error chained as the source, not squashed into a string of another variant.

use std::error::Error as _;
use std::sync::Arc;

use candle_core::Device;
use olx_core::dataset::{DatasetError, Episode, EpisodeMeta, EpisodeStore, SamplerConfig, Schema};
use olx_policy::error::PolicyError;
use olx_policy::train::{BatchSource, SequenceSource, SourceError, SourceKeys};

const T_O: usize = 2;
const H: usize = 4;

fn source(dir: &std::path::Path, keys: SourceKeys) -> Result<SequenceSource, PolicyError> {
    let schema = Schema::builder()
        .low_dim("pos", 2)
        .action("action", 2)
        .build()
        .unwrap();
    let mut store = EpisodeStore::create(dir.join("d.zarr"), schema.clone()).unwrap();
    for e in 0..2 {
        let mut b = Episode::builder(&schema);
        for t in 0..6 {
            let x = [e as f32, t as f32 * 0.1];
            b.push_f32("pos", &x).unwrap();
            b.push_f32("action", &x).unwrap();
        }
        let ep = b
            .meta(EpisodeMeta {
                seed: e,
                success: true,
                ..Default::default()
            })
            .build()
            .unwrap();
        store.append_episode(&ep).unwrap();
    }
    let buffer = Arc::new(store.load().unwrap());
    // `?` converts the SourceError into PolicyError::Source.
    Ok(SequenceSource::new(
        buffer,
        SamplerConfig::authors(H, T_O),
        keys,
        None,
    )?)
}

fn pos_keys() -> SourceKeys {
    SourceKeys {
        low_dim: vec!["pos".into()],
        ..SourceKeys::default()
    }
}

#[test]
fn out_of_range_window_is_a_dataset_error_with_its_source() {
    let dir = tempfile::tempdir().unwrap();
    let src = source(dir.path(), pos_keys()).unwrap();
    let n = src.len();
    assert!(n > 0);
    assert!(src.batch(&[0, n - 1], &Device::Cpu).is_ok());
    let e = src.batch(&[0, n + 7], &Device::Cpu).unwrap_err();
    assert!(matches!(e, PolicyError::Dataset(_)), "{e:?}");
    let inner = e
        .source()
        .and_then(|s| s.downcast_ref::<DatasetError>())
        .expect("the DatasetError is the source");
    assert!(
        e.to_string().contains(&inner.to_string()),
        "message `{e}` should include `{inner}`"
    );
    assert!(
        e.to_string().contains(&(n + 7).to_string()),
        "message `{e}` should name the bad index {}",
        n + 7
    );
}

#[test]
fn source_errors_convert_with_their_source() {
    let dir = tempfile::tempdir().unwrap();
    let keys = SourceKeys {
        low_dim: vec!["nope".into()],
        ..SourceKeys::default()
    };
    let e = match source(dir.path(), keys) {
        Ok(_) => panic!("a missing key must fail"),
        Err(e) => e,
    };
    assert!(
        matches!(&e, PolicyError::Source(SourceError::MissingKey { key, .. }) if key == "nope"),
        "{e:?}"
    );
    assert!(e
        .source()
        .and_then(|s| s.downcast_ref::<SourceError>())
        .is_some());
}
