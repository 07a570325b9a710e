//! GearInsertion against MuJoCo: the model (file and embedded copy agree, geometry matches the
//! task's constants), the robot holding its ready pose, seeded resets within the ranges, the
//! success test on gears placed by hand, bad actions, snapshots and configs.

use olx_core::control::Arm;
use olx_core::env::{Env, EnvError};
use olx_core::mj::{Data, Model};
use olx_tasks::gear::task::{
    base_quaternion, bore_position, shaft_position, GearTask, BASE_POS, GEAR_REST_Z,
    LARGE_GEAR_RADIUS,
};
use olx_tasks::gear::{load_model, GearConfig, GearInsertion, GearStart, ResetRanges, READY_POSE};
use std::f64::consts::PI;
use std::sync::Arc;

const MODEL_PATH: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../models/gear_insertion.xml");

/// Zero motion; `open` gripper or closed.
fn still(open: bool) -> [f64; 7] {
    [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, if open { 1.0 } else { -1.0 }]
}

fn dist(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).powi(2))
        .sum::<f64>()
        .sqrt()
}

#[test]
fn model_compiles_and_matches_the_task_geometry() {
    let file = Model::from_xml_path(MODEL_PATH).expect("gear_insertion.xml loads from disk");
    assert!(file.warnings().is_empty(), "{:?}", file.warnings());
    let model = load_model().expect("the embedded scene loads");
    assert!(model.warnings().is_empty(), "{:?}", model.warnings());
    for m in [&file, &*model] {
        // 7 arm + 2 finger joints, one free gear; 7 arm motors + the gripper.
        assert_eq!((m.nq(), m.nv(), m.nu()), (16, 15, 8));
        assert!((m.timestep() - 1.0 / 480.0).abs() < 1e-15);
        for cam in ["front", "wrist", "rear_left"] {
            m.camera(cam).unwrap();
        }
    }
    assert_eq!(file.ngeom(), model.ngeom());
    // The MJCF's shaft and bore sites are where the task's constants put them.
    let mut data = olx_core::mj::Data::new(&model).unwrap();
    data.reset_keyframe("ready").unwrap();
    data.forward().unwrap();
    let shaft = data.site_xpos(model.site("large_shaft").unwrap()).unwrap();
    let want = shaft_position(BASE_POS, base_quaternion());
    assert!(dist(&shaft, &want) < 1e-9, "{shaft:?} vs {want:?}");
    let gear = model.joint("large_gear").unwrap();
    let q = data.joint_qpos(gear).unwrap().to_vec();
    let bore = data
        .site_xpos(model.site("large_gear_bore").unwrap())
        .unwrap();
    let want = bore_position([q[0], q[1], q[2]], [q[3], q[4], q[5], q[6]]);
    assert!(dist(&bore, &want) < 1e-9, "{bore:?} vs {want:?}");
    assert_eq!(q[2], GEAR_REST_Z);
}

#[test]
fn robot_holds_the_ready_pose_and_the_gear_rests() {
    let mut env = GearInsertion::new().unwrap();
    let obs0 = env.reset(3).unwrap();
    let q0 = env.data().qpos()[..7].to_vec();
    assert!(dist(&q0, &READY_POSE) < 1e-12);
    // Fingers open; IsaacLab's ready pose points the tool down, tilted 23° forward (joint 6 at
    // 1.8 rad where 1.4 would be vertical).
    assert_eq!(&obs0.proprio[7..9], &[0.04, 0.04]);
    let [x, y] = [obs0.proprio[4], obs0.proprio[5]];
    let tool_z_up = 1.0 - 2.0 * (x * x + y * y);
    assert!(
        (tool_z_up + 0.4_f64.cos()).abs() < 1e-3,
        "tool z axis has world-z component {tool_z_up}"
    );
    for _ in 0..30 {
        let s = env.step(&still(true)).unwrap();
        assert!(s.failure.is_none(), "{:?}", s.failure);
    }
    let obs = env.observation().unwrap();
    let q = &env.data().qpos()[..7];
    let drift = q
        .iter()
        .zip(READY_POSE)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max);
    assert!(drift < 0.01, "joints drifted {drift} rad in 1 s: {q:?}");
    let ee_drift = dist(&obs.proprio[..3], &obs0.proprio[..3]);
    assert!(ee_drift < 0.002, "tool drifted {ee_drift} m in 1 s");
    let gear_drift = dist(&obs.privileged[..3], &obs0.privileged[..3]);
    assert!(gear_drift < 1e-3, "resting gear moved {gear_drift} m");
    assert!(
        env.data().warnings().is_empty(),
        "{:?}",
        env.data().warnings()
    );
}

#[test]
fn reset_is_seeded_and_within_the_ranges() {
    let mut env = GearInsertion::new().unwrap();
    let ranges = env.config().reset.clone();
    let mut first = Vec::new();
    for seed in 0..40 {
        let obs = env.reset(seed).unwrap();
        let again = env.reset(seed).unwrap();
        assert_eq!(obs, again, "seed {seed} is not reproducible");
        let g = &obs.privileged;
        assert!(g[0] >= ranges.x[0] && g[0] < ranges.x[1], "x {}", g[0]);
        assert!(g[1] >= ranges.y[0] && g[1] < ranges.y[1], "y {}", g[1]);
        assert_eq!(g[2], GEAR_REST_Z);
        // Flat: the quaternion is a pure yaw.
        assert!(g[4].abs() < 1e-12 && g[5].abs() < 1e-12);
        let yaw = 2.0 * g[6].atan2(g[3]);
        assert!((-PI..=PI).contains(&yaw));
        let start = GearStart {
            x: g[0],
            y: g[1],
            yaw,
        };
        assert!(GearTask::distance_to_plate(&start) >= LARGE_GEAR_RADIUS + ranges.clearance);
        assert!(env.task().admissible(&start));
        assert!(!env.is_success().unwrap());
        first.push(g[..2].to_vec());
    }
    first.dedup();
    assert_eq!(first.len(), 40, "different seeds gave the same start");
    // The samples cover the ranges (not a degenerate draw).
    let xs: Vec<f64> = first.iter().map(|p| p[0]).collect();
    let spread =
        xs.iter().cloned().fold(f64::MIN, f64::max) - xs.iter().cloned().fold(f64::MAX, f64::min);
    assert!(spread > 0.1, "x spread {spread}");
}

#[test]
fn success_for_a_gear_placed_on_its_shaft_and_not_off_it() {
    let mut env = GearInsertion::new().unwrap();
    // Seated by hand: the root on the base frame (IsaacLab's assembled pose).
    env.reset_with_gear(BASE_POS, base_quaternion()).unwrap();
    assert!(env.is_success().unwrap());
    let s = env.step(&still(true)).unwrap();
    assert!(s.success && s.done, "a seated gear must succeed: {s:?}");
    // A seated gear stays seated: one second of physics (arm held by gravity compensation).
    let model = load_model().unwrap();
    let arm = Arm::panda(&model).unwrap();
    let mut data = Data::new(&model).unwrap();
    data.reset_keyframe("ready").unwrap();
    let [w, x, y, z] = base_quaternion();
    let gear = model.joint("large_gear").unwrap();
    data.set_joint_qpos(gear, &[BASE_POS[0], BASE_POS[1], BASE_POS[2], w, x, y, z])
        .unwrap();
    for _ in 0..480 {
        data.step1().unwrap();
        let bias: [f64; 7] = arm.state(&data).unwrap().bias.into();
        arm.apply(&mut data, &bias).unwrap();
        data.step2().unwrap();
    }
    let q = data.joint_qpos(gear).unwrap().to_vec();
    assert!(
        env.task()
            .success([q[0], q[1], q[2]], [q[3], q[4], q[5], q[6]]),
        "the seated gear moved to {q:?}"
    );
    assert!(data.warnings().is_empty(), "{:?}", data.warnings());
    // 2 cm above the seat, on the shaft (held there at rest for the test): not seated.
    let above = [BASE_POS[0], BASE_POS[1], 0.02];
    env.reset_with_gear(above, base_quaternion()).unwrap();
    assert!(!env.is_success().unwrap());
    // Lying on the table beside the base: not seated.
    env.reset_to(GearStart {
        x: 0.35,
        y: -0.2,
        yaw: 0.3,
    })
    .unwrap();
    assert!(!env.is_success().unwrap());
    let s = env.step(&still(true)).unwrap();
    assert!(!s.success && !s.done);
    // The pure test at the thresholds: 4 mm off in xy passes, 6 mm does not.
    let task = env.task().clone();
    let q = base_quaternion();
    assert!(task.success([BASE_POS[0] + 0.004, BASE_POS[1], 0.002], q));
    assert!(!task.success([BASE_POS[0] + 0.006, BASE_POS[1], 0.0], q));
    assert!(!task.success([BASE_POS[0], BASE_POS[1], 0.004], q));
}

#[test]
fn bad_actions_are_errors_and_change_nothing() {
    let mut env = GearInsertion::new().unwrap();
    assert_eq!(env.step(&still(true)), Err(EnvError::NotReset));
    env.reset(1).unwrap();
    let before = env.observation().unwrap();
    assert_eq!(
        env.step(&[0.0; 6]),
        Err(EnvError::ActionLength {
            expected: 7,
            got: 6
        })
    );
    assert_eq!(
        env.step(&[0.0; 8]),
        Err(EnvError::ActionLength {
            expected: 7,
            got: 8
        })
    );
    let mut nan = still(true);
    nan[3] = f64::NAN;
    assert!(matches!(
        env.step(&nan),
        Err(EnvError::NonFiniteAction { index: 3, .. })
    ));
    nan[3] = f64::INFINITY;
    assert!(matches!(
        env.step(&nan),
        Err(EnvError::NonFiniteAction { index: 3, .. })
    ));
    assert_eq!(env.observation().unwrap(), before);
    assert_eq!(env.steps(), 0);
    // Out-of-range values are clipped, not errors.
    env.step(&[5.0, -5.0, 0.0, 0.0, 0.0, 0.0, 9.0]).unwrap();
    assert_eq!(env.steps(), 1);
}

#[test]
fn snapshot_and_restore_repeat_the_trajectory() {
    let mut env = GearInsertion::new().unwrap();
    env.reset(4).unwrap();
    let a = [0.1, -0.05, -0.1, 0.0, 0.0, 0.05, -1.0];
    env.step(&a).unwrap();
    let snap = env.snapshot().unwrap();
    let first: Vec<_> = (0..3).map(|_| env.step(&a).unwrap().obs).collect();
    env.restore(&snap).unwrap();
    let second: Vec<_> = (0..3).map(|_| env.step(&a).unwrap().obs).collect();
    assert_eq!(first, second);
    let mut foreign = snap.clone();
    foreign.task = vec![1.0];
    assert!(matches!(
        env.restore(&foreign),
        Err(EnvError::ForeignState(_))
    ));
}

#[test]
fn invalid_configs_are_rejected() {
    let model = load_model().unwrap();
    for cfg in [
        GearConfig {
            substeps: 0,
            ..GearConfig::default()
        },
        GearConfig {
            action_scale: -0.5,
            ..GearConfig::default()
        },
        GearConfig {
            workspace: [[0.5, 0.0, 0.0], [0.4, 1.0, 1.0]],
            ..GearConfig::default()
        },
        GearConfig {
            reset: ResetRanges {
                x: [0.5, 0.5],
                y: [-0.02, 0.0],
                ..ResetRanges::default()
            },
            ..GearConfig::default()
        },
    ] {
        let err = GearInsertion::with_model(cfg, Arc::clone(&model)).unwrap_err();
        assert!(matches!(err, EnvError::InvalidSpec { .. }), "{err}");
    }
    let mut cfg = GearConfig::default();
    cfg.osc.kp[0] = f64::NAN;
    assert!(matches!(
        GearInsertion::with_model(cfg, Arc::clone(&model)),
        Err(EnvError::InvalidSpec { .. })
    ));
    let env = GearInsertion::with_model(GearConfig::default(), model).unwrap();
    assert!((env.spec().control_hz - 30.0).abs() < 1e-9);
    assert_eq!(env.spec().max_steps, 400);
    assert_eq!(env.spec().action.len(), 7);
    assert_eq!(env.spec().observation("proprio").unwrap().len(), 9);
    assert_eq!(env.spec().observation("privileged").unwrap().len(), 11);
}
