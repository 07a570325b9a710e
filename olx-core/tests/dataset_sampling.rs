//! Sampler windows and padding, train/val split, normalizer.

use std::collections::BTreeMap;
use std::sync::Arc;

use ndarray::{array, ArrayD};
use olx_core::dataset::{
    split_episodes, ActionPrePad, ArrayData, DatasetError, Episode, FieldNormalizer, Normalizer,
    ReplayBuffer, SamplerConfig, Schema, SequenceSampler, SplitConfig,
};
use proptest::prelude::*;

/// Buffer with `pos[row] = 10·row` and `act[row] = (100 + row, −row)` over the given lengths.
fn encoded_buffer(lengths: &[usize]) -> ReplayBuffer {
    let schema = Schema::builder()
        .low_dim("pos", 1)
        .action("act", 2)
        .build()
        .unwrap();
    let n: usize = lengths.iter().sum();
    let pos: Vec<f32> = (0..n).map(|r| 10.0 * r as f32).collect();
    let act: Vec<f32> = (0..n)
        .flat_map(|r| [100.0 + r as f32, -(r as f32)])
        .collect();
    let mut data = BTreeMap::new();
    data.insert(
        "pos".to_string(),
        ArrayData::F32(ArrayD::from_shape_vec(vec![n, 1], pos).unwrap()),
    );
    data.insert(
        "act".to_string(),
        ArrayData::F32(ArrayD::from_shape_vec(vec![n, 2], act).unwrap()),
    );
    let mut ends = Vec::new();
    let mut acc = 0;
    for l in lengths {
        acc += l;
        ends.push(acc);
    }
    ReplayBuffer::from_arrays(schema, data, ends, None).unwrap()
}

fn obs_rows(s: &olx_core::dataset::Sample) -> Vec<f32> {
    s.obs["pos"].iter().map(|v| v / 10.0).collect()
}

/// Action slot → source row (+100 decoded), or `None` for a zero pad.
fn action_rows(s: &olx_core::dataset::Sample) -> Vec<Option<f32>> {
    s.action
        .rows()
        .into_iter()
        .map(|r| {
            if r[0] == 0.0 && r[1] == 0.0 {
                None
            } else {
                Some(r[0] - 100.0)
            }
        })
        .collect()
}

#[test]
fn authors_padding_hand_computed() {
    // Episode 0 has 2 steps (rows 0, 1), episode 1 has 3 steps (rows 2, 3, 4).
    // Horizon 4, T_o 2: pad_before 1, pad_after 3.
    let buf = Arc::new(encoded_buffer(&[2, 3]));
    let sampler = SequenceSampler::new(buf, SamplerConfig::authors(4, 2), None).unwrap();
    // Episode 0: idx ∈ [−1, 2 − 4 + 3 = 1] → 3 windows; episode 1: idx ∈ [−1, 2] → 4 windows.
    assert_eq!(sampler.len(), 7);
    let starts: Vec<(usize, isize)> = sampler
        .windows()
        .iter()
        .map(|w| (w.episode, w.start))
        .collect();
    assert_eq!(
        starts,
        vec![(0, -1), (0, 0), (0, 1), (1, -1), (1, 0), (1, 1), (1, 2)]
    );
    // diffusion_policy's index arrays for episode 1.
    let idx: Vec<[usize; 4]> = sampler.windows()[3..]
        .iter()
        .map(|w| [w.buffer_start, w.buffer_end, w.sample_start, w.sample_end])
        .collect();
    assert_eq!(
        idx,
        vec![[2, 5, 1, 4], [2, 5, 0, 3], [3, 5, 0, 2], [4, 5, 0, 1]]
    );

    let expected_obs: [[f32; 2]; 4] = [[2.0, 2.0], [2.0, 3.0], [3.0, 4.0], [4.0, 4.0]];
    let expected_act: [[Option<f32>; 4]; 4] = [
        [None, Some(2.0), Some(3.0), Some(4.0)],
        [Some(2.0), Some(3.0), Some(4.0), Some(4.0)],
        [Some(3.0), Some(4.0), Some(4.0), Some(4.0)],
        [Some(4.0), Some(4.0), Some(4.0), Some(4.0)],
    ];
    for k in 0..4 {
        let s = sampler.get(3 + k).unwrap();
        assert_eq!(s.obs["pos"].shape(), &[2, 1]);
        assert_eq!(s.action.shape(), &[4, 2]);
        assert_eq!(obs_rows(&s), expected_obs[k].to_vec(), "window {k}");
        assert_eq!(action_rows(&s), expected_act[k].to_vec(), "window {k}");
        assert!(s.cond.is_empty());
    }
    // The zero pad is a raw zero in both action dimensions.
    assert_eq!(
        sampler.get(3).unwrap().action.row(0).to_vec(),
        vec![0.0, 0.0]
    );
}

#[test]
fn diffusion_policy_padding_hand_computed() {
    // Length-3 episode, horizon 4, T_o 2, T_a 2: pad_before 1, pad_after 1 → idx ∈ [−1, 0].
    let buf = Arc::new(encoded_buffer(&[3]));
    let sampler =
        SequenceSampler::new(buf, SamplerConfig::diffusion_policy(4, 2, 2), None).unwrap();
    assert_eq!(sampler.len(), 2);
    let first = sampler.get(0).unwrap();
    assert_eq!(obs_rows(&first), vec![0.0, 0.0]);
    assert_eq!(
        action_rows(&first),
        vec![Some(0.0), Some(0.0), Some(1.0), Some(2.0)]
    );
    let second = sampler.get(1).unwrap();
    assert_eq!(obs_rows(&second), vec![0.0, 1.0]);
    assert_eq!(
        action_rows(&second),
        vec![Some(0.0), Some(1.0), Some(2.0), Some(2.0)]
    );
    assert!(matches!(
        sampler.get(2),
        Err(DatasetError::IndexOutOfRange {
            index: 2,
            len: 2,
            ..
        })
    ));
}

#[test]
fn mask_selects_episodes_and_batch_stacks() {
    let buf = Arc::new(encoded_buffer(&[3, 4, 5]));
    let cfg = SamplerConfig::authors(3, 2);
    let sampler = SequenceSampler::new(buf.clone(), cfg, Some(&[true, false, true])).unwrap();
    assert!(sampler.windows().iter().all(|w| w.episode != 1));
    // Per episode: n − 3 + 1 + 2 + 1 = n + 1 windows.
    assert_eq!(sampler.len(), 4 + 6);
    let batch = sampler.batch(&[5, 0, 5]).unwrap();
    assert_eq!(batch.len(), 3);
    assert_eq!(batch.obs["pos"].shape(), &[3, 2, 1]);
    assert_eq!(batch.action.shape(), &[3, 3, 2]);
    for (b, i) in [5, 0, 5].into_iter().enumerate() {
        let s = sampler.get(i).unwrap();
        assert_eq!(batch.action.index_axis(ndarray::Axis(0), b), s.action);
        assert_eq!(
            batch.obs["pos"].index_axis(ndarray::Axis(0), b),
            s.obs["pos"]
        );
    }
    assert!(matches!(
        SequenceSampler::new(buf.clone(), cfg, Some(&[true])),
        Err(DatasetError::Config(_))
    ));
    assert!(matches!(
        SequenceSampler::new(buf, SamplerConfig::authors(2, 3), None),
        Err(DatasetError::Config(_))
    ));
}

#[test]
fn images_become_channel_first_unit_floats_and_cond_is_padded() {
    let schema = Schema::builder()
        .image("cam", 2, 3)
        .condition("task", 2)
        .action("a", 1)
        .build()
        .unwrap();
    let mut b = Episode::builder(&schema);
    for t in 0..2u8 {
        // Pixel (h, w) channel c = 100·t + 10·h·3 + 10·w + c... kept small and distinct.
        let img: Vec<u8> = (0..2)
            .flat_map(|h| {
                (0..3).flat_map(move |w| (0..3).map(move |c| 100 * t + 30 * h + 10 * w + c))
            })
            .collect();
        b.push_u8("cam", &img).unwrap();
        b.push_f32("task", &[f32::from(t), 1.0 - f32::from(t)])
            .unwrap();
        b.push_f32("a", &[1.0]).unwrap();
    }
    let ep = b.build().unwrap();
    let buf = Arc::new(ReplayBuffer::from_episodes(schema, [&ep]).unwrap());
    let sampler = SequenceSampler::new(buf, SamplerConfig::authors(2, 2), None).unwrap();
    // idx ∈ [−1, 2 − 2 + 1 = 1].
    assert_eq!(sampler.len(), 3);
    let s = sampler.get(0).unwrap();
    let img = &s.obs["cam"];
    assert_eq!(img.shape(), &[2, 3, 2, 3]);
    for t in 0..2 {
        for c in 0..3 {
            for h in 0..2 {
                for w in 0..3 {
                    // Window 0 starts at frame −1: both slots show frame 0.
                    let want = f32::from((30 * h + 10 * w + c) as u8) / 255.0;
                    assert_eq!(img[[t, c, h, w]], want);
                }
            }
        }
    }
    assert_eq!(s.cond["task"], array![[0.0f32, 1.0], [0.0, 1.0]].into_dyn());
    let last = sampler.get(2).unwrap();
    assert_eq!(
        last.cond["task"],
        array![[1.0f32, 0.0], [1.0, 0.0]].into_dyn()
    );
    assert_eq!(
        last.obs["cam"][[0, 2, 1, 2]],
        f32::from(100u8 + 30 + 20 + 2) / 255.0
    );
    // The action before the start is a raw zero, the rest repeat.
    assert_eq!(s.action.column(0).to_vec(), vec![0.0, 1.0]);
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    #[test]
    fn every_window_matches_source_rows(
        lengths in prop::collection::vec(1usize..12, 1..5),
        horizon in 1usize..9,
        obs_frac in 0.0f64..1.0,
        pad_before in 0usize..11,
        pad_after in 0usize..11,
        zero_pad in any::<bool>(),
    ) {
        let n_obs = 1 + ((horizon - 1) as f64 * obs_frac) as usize;
        let cfg = SamplerConfig {
            horizon,
            n_obs_steps: n_obs,
            pad_before,
            pad_after,
            action_pre_pad: if zero_pad { ActionPrePad::Zero } else { ActionPrePad::RepeatFirst },
        };
        let buf = Arc::new(encoded_buffer(&lengths));
        let sampler = SequenceSampler::new(buf, cfg, None).unwrap();
        let pb = pad_before.min(horizon - 1) as isize;
        let pa = pad_after.min(horizon - 1) as isize;
        let expected: usize = lengths
            .iter()
            .map(|&n| (n as isize - horizon as isize + pb + pa + 1).max(0) as usize)
            .sum();
        prop_assert_eq!(sampler.len(), expected);
        let mut start = 0usize;
        let mut starts = Vec::new();
        for &n in &lengths { starts.push(start); start += n; }
        for i in 0..sampler.len() {
            let w = sampler.windows()[i];
            prop_assert!(w.start >= -pb && w.start <= w.episode_len as isize - horizon as isize + pa);
            let s0 = starts[w.episode] as isize;
            let n = lengths[w.episode] as isize;
            let sample = sampler.get(i).unwrap();
            for j in 0..n_obs {
                let f = (w.start + j as isize).clamp(0, n - 1);
                prop_assert_eq!(sample.obs["pos"][[j, 0]], 10.0 * (s0 + f) as f32);
            }
            for j in 0..horizon {
                let f = w.start + j as isize;
                let row = sample.action.row(j);
                if f < 0 && zero_pad {
                    prop_assert_eq!(row.to_vec(), vec![0.0, 0.0]);
                } else {
                    let r = (s0 + f.clamp(0, n - 1)) as f32;
                    prop_assert_eq!(row.to_vec(), vec![100.0 + r, -r]);
                }
            }
        }
    }
}

#[test]
fn split_sizes_and_determinism() {
    let cfg = |val_ratio, seed| SplitConfig {
        val_ratio,
        seed,
        max_train_episodes: None,
    };
    for (n, r, n_val) in [
        (20, 0.05, 1),
        (100, 0.1, 10),
        (1, 0.5, 0),
        (2, 0.9, 1),
        (10, 0.01, 1),
        (50, 0.05, 2), // 2.5 rounds half to even, as Python's round
        (30, 0.05, 2),
        (40, 0.0, 0),
    ] {
        let s = split_episodes(n, &cfg(r, 42)).unwrap();
        assert_eq!(s.val_indices().len(), n_val, "n {n} ratio {r}");
        assert_eq!(s.train_indices().len(), n - n_val);
        assert!(s.train.iter().zip(&s.val).all(|(t, v)| t != v));
    }
    let a = split_episodes(100, &cfg(0.1, 7)).unwrap();
    assert_eq!(a, split_episodes(100, &cfg(0.1, 7)).unwrap());
    let differs = (8..12).any(|seed| split_episodes(100, &cfg(0.1, seed)).unwrap() != a);
    assert!(differs);

    let capped = split_episodes(
        100,
        &SplitConfig {
            val_ratio: 0.1,
            seed: 7,
            max_train_episodes: Some(30),
        },
    )
    .unwrap();
    assert_eq!(capped.val, a.val);
    assert_eq!(capped.train_indices().len(), 30);
    assert!(capped.train_indices().iter().all(|&i| a.train[i]));

    for bad in [1.0, -0.1, f64::NAN] {
        assert!(matches!(
            split_episodes(10, &cfg(bad, 0)),
            Err(DatasetError::Config(_))
        ));
    }
}

#[test]
fn normalizer_limits_rule_and_round_trip() {
    let schema = Schema::builder()
        .low_dim("state", 3)
        .image("cam", 1, 1)
        .action("action", 2)
        .build()
        .unwrap();
    let mut b = Episode::builder(&schema);
    // state dims: [2..6], constant 3.0, tiny range 5e-5; action dims [−1..3], [0..10].
    let rows = [
        ([2.0f32, 3.0, 1.0], [-1.0f32, 0.0]),
        ([6.0, 3.0, 1.00005], [3.0, 10.0]),
        ([4.0, 3.0, 1.0], [1.0, 5.0]),
    ];
    for (s, a) in rows {
        b.push_f32("state", &s).unwrap();
        b.push_f32("action", &a).unwrap();
        b.push_u8("cam", &[0, 128, 255]).unwrap();
    }
    let buf = ReplayBuffer::from_episodes(schema, [&b.build().unwrap()]).unwrap();
    let norm = Normalizer::fit(&buf).unwrap();
    assert_eq!(norm.get("cam"), Some(&FieldNormalizer::Identity));

    let mut x = [2.0f32, 3.0, 1.0, 6.0, 3.0, 1.00005, 4.0, 3.0, 1.0];
    norm.normalize("state", &mut x).unwrap();
    let want = [-1.0f32, 0.0, 0.0, 1.0, 0.0, 1.00005 - 1.0, 0.0, 0.0, 0.0];
    for (g, w) in x.iter().zip(want) {
        assert!((g - w).abs() < 1e-6, "{x:?}");
    }
    norm.unnormalize("state", &mut x).unwrap();
    for (g, w) in x
        .iter()
        .zip([2.0f32, 3.0, 1.0, 6.0, 3.0, 1.00005, 4.0, 3.0, 1.0])
    {
        assert!((g - w).abs() < 1e-5, "{x:?}");
    }

    let a = buf.f32("action").unwrap().to_owned();
    let an = norm.normalize_array("action", a.view()).unwrap();
    assert_eq!(
        an,
        array![[-1.0f32, -1.0], [1.0, 1.0], [0.0, 0.0]].into_dyn()
    );
    let back = norm.unnormalize_array("action", an.view()).unwrap();
    assert!(back.iter().zip(a.iter()).all(|(p, q)| (p - q).abs() < 1e-6));

    let json = norm.to_json().unwrap();
    assert_eq!(Normalizer::from_json(&json).unwrap(), norm);

    assert!(matches!(
        norm.normalize("nope", &mut [0.0]),
        Err(DatasetError::NotNormalized { .. })
    ));
    assert!(matches!(
        norm.normalize("action", &mut [0.0; 3]),
        Err(DatasetError::NormalizerDim { dim: 2, len: 3, .. })
    ));
    let wrong = ndarray::Array2::<f32>::zeros((2, 3));
    assert!(matches!(
        norm.normalize_array("action", wrong.view()),
        Err(DatasetError::NormalizerDim { .. })
    ));
    assert!(matches!(
        Normalizer::fit_keys(&buf, &["cam"]),
        Err(DatasetError::WrongDtype { .. })
    ));
}

#[test]
fn normalize_batch_maps_actions_and_low_dim_obs() {
    let buf = Arc::new(encoded_buffer(&[4, 3]));
    let norm = Normalizer::fit(&buf).unwrap();
    let sampler = SequenceSampler::new(buf.clone(), SamplerConfig::authors(3, 2), None).unwrap();
    let idx: Vec<usize> = (0..sampler.len()).collect();
    let raw = sampler.batch(&idx).unwrap();
    let mut batch = raw.clone();
    norm.normalize_batch(&mut batch, "act").unwrap();
    // pos spans 0..60 over the 7 rows, act[0] spans 100..106, act[1] spans −6..0.
    for (r, n) in raw.obs["pos"].iter().zip(batch.obs["pos"].iter()) {
        assert!((n - (r / 60.0 * 2.0 - 1.0)).abs() < 1e-6);
    }
    for (r, n) in raw.action.rows().into_iter().zip(batch.action.rows()) {
        if r[0] == 0.0 {
            continue; // zero pre-padding lies outside the fitted range
        }
        assert!((n[0] - ((r[0] - 100.0) / 6.0 * 2.0 - 1.0)).abs() < 1e-5);
        assert!((n[1] - ((r[1] + 6.0) / 6.0 * 2.0 - 1.0)).abs() < 1e-5);
    }
    assert!(batch
        .action
        .iter()
        .zip(raw.action.iter())
        .any(|(n, r)| n != r));
    assert!(matches!(
        norm.normalize_batch(&mut raw.clone(), "missing"),
        Err(DatasetError::NotNormalized { .. })
    ));
}
