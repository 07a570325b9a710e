//! Push-T environment: specs, seeded resets, overlap, success, bad actions, determinism,
//! snapshots and physical sanity of the scene.

use olx_core::env::{Env, EnvError};
use olx_tasks::pusht::overlap::OverlapRaster;
use olx_tasks::pusht::{Pose2, PushT, PushTConfig, PushTTask, Variant};

#[test]
fn specs_are_published() {
    let m = PushT::new(Variant::M).unwrap();
    let s = m.spec();
    assert_eq!(s.name, "PushT-M");
    assert_eq!(s.action.len(), 2);
    assert_eq!(s.action.high, vec![0.05, 0.05]);
    assert_eq!(s.max_steps, 200);
    assert!(
        (s.control_hz - 10.0).abs() < 1e-9,
        "control rate {}",
        s.control_hz
    );
    assert_eq!(s.observation("proprio").unwrap().len(), 3);
    assert_eq!(s.observation("privileged").unwrap().len(), 3);
    let d = PushT::new(Variant::D).unwrap();
    assert_eq!(d.spec().max_steps, 750);
    assert!(d.spec().action.contains(&d.config().pusher_start));
}

#[test]
fn seeded_reset_is_deterministic() {
    let mut a = PushT::new(Variant::M).unwrap();
    let mut b = PushT::new(Variant::M).unwrap();
    let oa = a.reset(42).unwrap();
    let ob = b.reset(42).unwrap();
    assert_eq!(oa, ob);
    let oc = a.reset(43).unwrap();
    assert_ne!(oa.privileged, oc.privileged);
    assert_eq!(oa.proprio[..2], PushTConfig::m().pusher_start);
}

#[test]
fn overlap_is_one_at_goal_zero_far_and_partial_when_shifted() {
    let raster = OverlapRaster::new();
    let goal = PushTConfig::m().goal;
    assert_eq!(raster.overlap(&goal, &goal), 1.0);
    let far = Pose2::new(goal.x + 0.5, goal.y, goal.yaw);
    assert_eq!(raster.overlap(&far, &goal), 0.0);
    // Shift 5 cm along the goal's x axis: the bar keeps (0.20 − 0.05) × 0.05 of its area, the
    // 5 cm wide stem none of it: 0.0075 / 0.0175 = 3/7.
    let shifted = Pose2 {
        x: goal.x + 0.05 * goal.yaw.cos(),
        y: goal.y + 0.05 * goal.yaw.sin(),
        yaw: goal.yaw,
    };
    let o = raster.overlap(&shifted, &goal);
    assert!((o - 3.0 / 7.0).abs() < 0.03, "overlap {o}");
    // A half turn about the T origin: the flipped bar covers 0.05 × 0.05 of the stem, the
    // flipped stem 0.05 × 0.05 of the bar, and the stems share 0.05 × 0.025 around the origin:
    // 0.00625 / 0.0175 = 5/14.
    let flipped = Pose2 {
        yaw: goal.yaw + std::f64::consts::PI,
        ..goal
    };
    let f = raster.overlap(&flipped, &goal);
    assert!((f - 5.0 / 14.0).abs() < 0.03, "overlap {f}");
}

#[test]
fn m_success_at_goal_and_not_when_shifted() {
    let task = PushTTask::new(PushTConfig::m());
    let g = task.config().goal;
    assert!(task.success(&g, [0.0, 0.0]));
    let shifted = Pose2 {
        x: g.x + 0.05 * g.yaw.cos(),
        y: g.y + 0.05 * g.yaw.sin(),
        yaw: g.yaw,
    };
    assert!(!task.success(&shifted, [0.0, 0.0]));
}

#[test]
fn episode_at_goal_succeeds_on_first_step() {
    // M: the T starts on the goal; a zero action keeps it there.
    let mut env = PushT::new(Variant::M).unwrap();
    env.reset_to(env.config().goal).unwrap();
    let s = env.step(&[0.0, 0.0]).unwrap();
    assert!(s.success && s.done && !s.truncated && s.failure.is_none());
    assert!(matches!(
        env.step(&[0.0, 0.0]),
        Err(EnvError::EpisodeOver { step: 1 })
    ));
    // D: T on the goal, pusher at its start: success; pusher away: not yet.
    let mut env = PushT::new(Variant::D).unwrap();
    env.reset_to(env.config().goal).unwrap();
    let start = env.config().pusher_start;
    let s = env.step(&[start[0] + 0.1, start[1]]).unwrap();
    assert!(!s.success && !s.done);
    let s = env.step(&start).unwrap();
    assert!(s.success, "pusher at {:?}", s.obs.proprio);
}

#[test]
fn bad_actions_error_and_leave_the_episode_usable() {
    let mut env = PushT::new(Variant::M).unwrap();
    assert_eq!(env.step(&[0.0, 0.0]).unwrap_err(), EnvError::NotReset);
    env.reset(3).unwrap();
    let before = env.snapshot().unwrap();
    assert_eq!(
        env.step(&[0.0]).unwrap_err(),
        EnvError::ActionLength {
            expected: 2,
            got: 1
        }
    );
    match env.step(&[0.01, f64::NAN]) {
        Err(EnvError::NonFiniteAction { index: 1, value }) => assert!(value.is_nan()),
        other => panic!("unexpected {other:?}"),
    }
    let after = env.snapshot().unwrap();
    assert_eq!(before, after);
    let s = env.step(&[0.01, 0.0]).unwrap();
    assert!(!s.done);
    assert_eq!(env.steps(), 1);
}

fn run(env: &mut PushT, seed: u64, actions: &[[f64; 2]]) -> Vec<Vec<f64>> {
    env.reset(seed).unwrap();
    let mut out = Vec::new();
    for a in actions {
        let s = env.step(a).unwrap();
        let mut v = s.obs.proprio.clone();
        v.extend(&s.obs.privileged);
        out.push(v);
        if s.done {
            break;
        }
    }
    out
}

/// Pushes straight through the T: from the start toward the T and on.
fn sweep_actions(env: &PushT, seed: u64) -> Vec<[f64; 2]> {
    let tee = env.task().sample_tee(seed);
    let start = env.config().pusher_start;
    let (dx, dy) = (tee.x - start[0], tee.y - start[1]);
    let n = dx.hypot(dy);
    (0..40).map(|_| [0.03 * dx / n, 0.03 * dy / n]).collect()
}

#[test]
fn same_actions_give_bit_identical_trajectories_and_snapshots_replay() {
    let mut env = PushT::new(Variant::M).unwrap();
    let actions = sweep_actions(&env, 11);
    let a = run(&mut env, 11, &actions);
    let b = run(&mut env, 11, &actions);
    assert_eq!(a, b);
    // The sweep moves the T.
    assert!((a[0][3] - a.last().unwrap()[3]).abs() + (a[0][4] - a.last().unwrap()[4]).abs() > 0.01);
    // Restore mid-episode and replay the rest.
    env.reset(11).unwrap();
    for act in &actions[..15] {
        env.step(act).unwrap();
    }
    let snap = env.snapshot().unwrap();
    let first: Vec<_> = actions[15..]
        .iter()
        .map(|act| env.step(act).unwrap().obs)
        .collect();
    env.restore(&snap).unwrap();
    let again: Vec<_> = actions[15..]
        .iter()
        .map(|act| env.step(act).unwrap().obs)
        .collect();
    assert_eq!(first, again);
    // A snapshot of the other variant is refused.
    let mut d =
        PushT::with_model(PushTConfig::d(), olx_tasks::pusht::load_model().unwrap()).unwrap();
    d.reset(0).unwrap();
    assert!(matches!(d.restore(&snap), Err(EnvError::ForeignState(_))));
}

#[test]
fn pushed_tee_slides_flat_and_time_limit_truncates() {
    let mut env = PushT::new(Variant::M).unwrap();
    for seed in 0..3 {
        let actions = sweep_actions(&env, seed);
        env.reset(seed).unwrap();
        let start = env.tee_pose().unwrap();
        for a in &actions {
            let s = env.step(a).unwrap();
            assert!(s.failure.is_none(), "seed {seed}: {:?}", s.failure);
            let q = env.data().qpos();
            // qpos: pusher x, y, then the T's free joint (x, y, z, w, qx, qy, qz).
            assert!(
                (q[4] - 0.02).abs() < 0.002,
                "seed {seed}: T height {}",
                q[4]
            );
            assert!(
                q[6].abs() < 0.02 && q[7].abs() < 0.02,
                "seed {seed}: T tilts {:?}",
                &q[5..9]
            );
            if s.done {
                break;
            }
        }
        assert!(
            env.tee_pose().unwrap().distance(&start) > 0.02,
            "seed {seed}: T did not move"
        );
    }
    let mut cfg = PushTConfig::m();
    cfg.max_steps = 3;
    let mut env = PushT::with_model(cfg, olx_tasks::pusht::load_model().unwrap()).unwrap();
    env.reset(0).unwrap();
    assert!(!env.step(&[0.0, 0.0]).unwrap().done);
    assert!(!env.step(&[0.0, 0.0]).unwrap().done);
    let s = env.step(&[0.0, 0.0]).unwrap();
    assert!(s.truncated && s.done && !s.success);
}

#[test]
fn actions_are_clipped_to_the_spec() {
    let mut env = PushT::new(Variant::M).unwrap();
    env.reset(5).unwrap();
    let p0 = env.pusher_xy().unwrap();
    env.step(&[1.0, 0.0]).unwrap();
    let p1 = env.pusher_xy().unwrap();
    assert!(
        (p1[0] - p0[0] - 0.05).abs() < 0.003,
        "moved {}",
        p1[0] - p0[0]
    );
    assert!((p1[1] - p0[1]).abs() < 1e-3);
}

#[test]
fn invalid_configs_are_rejected() {
    let model = olx_tasks::pusht::load_model().unwrap();
    for broken in [
        PushTConfig {
            substeps: 0,
            ..PushTConfig::m()
        },
        PushTConfig {
            max_steps: 0,
            ..PushTConfig::d()
        },
        PushTConfig {
            max_delta: f64::NAN,
            ..PushTConfig::m()
        },
        PushTConfig {
            max_delta: -0.01,
            ..PushTConfig::m()
        },
    ] {
        let err = PushT::with_model(broken.clone(), model.clone()).unwrap_err();
        assert!(
            matches!(err, EnvError::InvalidSpec { .. }),
            "{broken:?}: {err}"
        );
    }
}
