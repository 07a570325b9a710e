//! FurnitureSimOneLeg against MuJoCo: the model (file and embedded copy agree), the robot holding
//! its reset pose, seeded resets within the ranges, bad actions, snapshots, the success test on
//! parts placed by hand, and the screw thread driven through the gripper.

use olx_core::control::nalgebra::{Quaternion, UnitQuaternion, Vector3};
use olx_core::env::{Env, EnvError, Observation};
use olx_core::mj::Model;
use olx_tasks::furniture::task::{
    assembled_leg_pose, unit, PartPose, LEG_HALF_LENGTH, PLATE_HALF_THICKNESS, PLATE_SEATED,
    PLATE_START, TARGET_HOLE,
};
use olx_tasks::furniture::{
    load_model, rot6d, still, FurnitureOneLeg, OneLegConfig, OneLegTask, ResetRanges, RESET_JOINTS,
};
use std::f64::consts::PI;

const MODEL_PATH: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/../models/furniture_one_leg.xml"
);
const PITCH: f64 = 0.0094;

fn bits(obs: &Observation) -> Vec<u64> {
    obs.proprio
        .iter()
        .chain(&obs.privileged)
        .map(|v| v.to_bits())
        .collect()
}

#[test]
fn model_compiles_and_the_robot_holds_its_reset_pose() {
    let file = Model::from_xml_path(MODEL_PATH).expect("furniture_one_leg.xml loads from disk");
    assert!(file.warnings().is_empty(), "{:?}", file.warnings());
    let model = load_model().unwrap();
    assert!(model.warnings().is_empty(), "{:?}", model.warnings());
    for m in [&file, &*model] {
        // 7 arm + 2 finger joints, two free parts; 7 arm motors + the gripper.
        assert_eq!((m.nq(), m.nv(), m.nu()), (23, 21, 8));
        assert!((m.timestep() - 0.001).abs() < 1e-15);
        for cam in ["front", "wrist"] {
            m.camera(cam).unwrap();
        }
    }
    assert_eq!(file.ngeom(), model.ngeom());
    let mut env = FurnitureOneLeg::new().unwrap();
    assert!((env.spec().control_hz - 20.0).abs() < 1e-9);
    let obs0 = env.reset(3).unwrap();
    assert_eq!((obs0.proprio.len(), obs0.privileged.len()), (16, 14));
    let q0 = env.data().qpos()[..7].to_vec();
    assert_eq!(q0, RESET_JOINTS.to_vec());
    for _ in 0..20 {
        let s = env.step(&still(-1.0)).unwrap();
        assert!(s.failure.is_none(), "{:?}", s.failure);
    }
    let q = &env.data().qpos()[..7];
    let drift = q
        .iter()
        .zip(RESET_JOINTS)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max);
    assert!(drift < 0.01, "joints drifted {drift} rad");
    let obs = env.observation().unwrap();
    let moved = |a: &[f64], b: &[f64]| {
        a.iter()
            .zip(b)
            .map(|(x, y)| (x - y).powi(2))
            .sum::<f64>()
            .sqrt()
    };
    assert!(moved(&obs.proprio[..3], &obs0.proprio[..3]) < 0.002);
    // The parts rest where they were put (within a millimetre).
    assert!(moved(&obs.privileged[..3], &obs0.privileged[..3]) < 0.001);
    assert!(moved(&obs.privileged[7..10], &obs0.privileged[7..10]) < 0.001);
    // Fingers open: the gap between the pads is the full 8 cm.
    assert!(obs.proprio[15] > 0.078, "width {}", obs.proprio[15]);
}

#[test]
fn resets_are_seeded_and_respect_the_ranges() {
    let task = OneLegTask::new(ResetRanges::default());
    let r = ResetRanges::default();
    for seed in 0..200 {
        let s = task.sample_start(seed).unwrap();
        assert_eq!(s, task.sample_start(seed).unwrap());
        assert!(task.admissible(&s), "seed {seed}: {s:?}");
        for (got, nominal) in s.plate_xy.iter().zip(PLATE_START) {
            assert!((got - nominal).abs() <= r.pos);
        }
        assert!(s.plate_yaw.abs() <= r.yaw && s.leg_yaw.abs() <= r.yaw);
        // The leg's x range is cut to one side by FurnitureBench's position limits.
        assert!(s.leg_xy[0] >= r.limits[0] && s.leg_xy[0] <= r.limits[0] + 2.0 * r.pos);
    }
    let mut env = FurnitureOneLeg::new().unwrap();
    let a = env.reset(11).unwrap();
    env.step(&still(1.0)).unwrap();
    let b = env.reset(11).unwrap();
    assert_eq!(bits(&a), bits(&b));
    let c = env.reset(12).unwrap();
    assert_ne!(bits(&a), bits(&c));
    // The parts are where the sampled start puts them.
    let s = task.sample_start(11).unwrap();
    let (lp, _) = s.leg_pose();
    assert!((a.privileged[0] - lp[0]).abs() < 1e-12 && (a.privileged[1] - lp[1]).abs() < 1e-12);
    assert!((a.privileged[7] - s.plate_xy[0]).abs() < 1e-12);
}

#[test]
fn bad_actions_error_without_changing_anything() {
    let mut env = FurnitureOneLeg::new().unwrap();
    assert!(matches!(env.step(&still(0.0)), Err(EnvError::NotReset)));
    env.reset(5).unwrap();
    env.step(&still(1.0)).unwrap();
    let before = env.snapshot().unwrap();
    assert!(matches!(
        env.step(&[0.0; 9]),
        Err(EnvError::ActionLength { .. })
    ));
    let mut nan = still(0.0);
    nan[4] = f64::NAN;
    assert!(matches!(
        env.step(&nan),
        Err(EnvError::NonFiniteAction { index: 4, .. })
    ));
    let mut degenerate = still(0.0);
    degenerate[3..9].copy_from_slice(&[0.0; 6]);
    assert!(matches!(
        env.step(&degenerate),
        Err(EnvError::InvalidSpec { .. })
    ));
    assert_eq!(env.snapshot().unwrap(), before);
    assert!(env.gripper_closed());
    // Configs are validated.
    let bad = OneLegConfig {
        max_delta_pos: -1.0,
        ..OneLegConfig::default()
    };
    assert!(FurnitureOneLeg::with_model(bad, load_model().unwrap()).is_err());
}

#[test]
fn snapshots_restore_the_episode_bit_for_bit() {
    let mut env = FurnitureOneLeg::new().unwrap();
    env.reset(2).unwrap();
    let mut a = still(1.0);
    a[0] = 0.02;
    a[2] = -0.01;
    for _ in 0..3 {
        env.step(&a).unwrap();
    }
    let snap = env.snapshot().unwrap();
    let mut b = still(0.005); // inside the dead band: keeps "closed"
    b[1] = -0.015;
    let first: Vec<Vec<u64>> = (0..4).map(|_| bits(&env.step(&b).unwrap().obs)).collect();
    env.restore(&snap).unwrap();
    assert!(env.gripper_closed());
    let again: Vec<Vec<u64>> = (0..4).map(|_| bits(&env.step(&b).unwrap().obs)).collect();
    assert_eq!(first, again);
    let mut foreign = snap.clone();
    foreign.task = vec![0.5];
    assert!(matches!(
        env.restore(&foreign),
        Err(EnvError::ForeignState(_))
    ));
}

fn seated_plate() -> PartPose {
    (
        [PLATE_SEATED[0], PLATE_SEATED[1], PLATE_HALF_THICKNESS],
        [1.0, 0.0, 0.0, 0.0],
    )
}

/// The leg standing in the target hole `lift` above flush, twisted by `twist` (rad).
fn leg_in_hole(plate: &PartPose, lift: f64, twist: f64) -> PartPose {
    let (mut p, q) = assembled_leg_pose(plate, TARGET_HOLE);
    p[2] += lift;
    let r = unit(q) * UnitQuaternion::from_axis_angle(&Vector3::z_axis(), twist);
    (p, [r.w, r.i, r.j, r.k])
}

#[test]
fn success_needs_the_leg_flush_and_aligned() {
    let mut env = FurnitureOneLeg::new().unwrap();
    let plate = seated_plate();
    env.reset_with_parts(plate, leg_in_hole(&plate, 0.0, 0.0))
        .unwrap();
    assert!(env.is_success().unwrap());
    env.reset_with_parts(plate, leg_in_hole(&plate, 0.006, 0.0))
        .unwrap();
    assert!(!env.is_success().unwrap());
    env.reset_with_parts(plate, leg_in_hole(&plate, 0.0, 25f64.to_radians()))
        .unwrap();
    assert!(!env.is_success().unwrap());
    // A flush leg stays assembled (and is reported so) while the arm holds still.
    env.reset_with_parts(plate, leg_in_hole(&plate, 0.0, 0.0))
        .unwrap();
    let s = env.step(&still(-1.0)).unwrap();
    assert!(s.success && s.done, "{s:?}");
}

fn top_down(yaw: f64) -> UnitQuaternion<f64> {
    let (s, c) = (yaw / 2.0).sin_cos();
    UnitQuaternion::from_quaternion(Quaternion::new(0.0, c, s, 0.0))
}

/// One step of a proportional driver toward a tool pose (the expert's action law).
fn drive(
    env: &mut FurnitureOneLeg,
    obs: &Observation,
    pos: Vector3<f64>,
    rot: UnitQuaternion<f64>,
    grip: f64,
) -> Observation {
    let p = &obs.proprio;
    let r = rot6d::from_rot6d(&p[3..9]).unwrap();
    let dp = (pos - Vector3::new(p[0], p[1], p[2])) * 2.0;
    let m = dp.amax().max(0.025);
    let dp = dp * (0.025 / m);
    let mut rv = (r.inverse() * rot).scaled_axis();
    if rv.norm() > 0.349 {
        rv *= 0.349 / rv.norm();
    }
    let mut a = vec![dp.x, dp.y, dp.z];
    a.extend_from_slice(&rot6d::to_rot6d(&UnitQuaternion::from_scaled_axis(rv)));
    a.push(grip);
    env.step(&a).unwrap().obs
}

fn tool_yaw(obs: &Observation) -> f64 {
    let r = rot6d::from_rot6d(&obs.proprio[3..9]).unwrap();
    let x = r * Vector3::x();
    // Tool yaw in (−π/2, 3π/2]: the range the screw turns use (joint 7 stays inside its limits).
    let y = x.y.atan2(x.x);
    if y <= -PI / 2.0 {
        y + 2.0 * PI
    } else {
        y
    }
}

/// Grasps the standing leg's top from above at tool yaw `yaw`; returns the observation.
fn grasp_top(env: &mut FurnitureOneLeg, mut obs: Observation, yaw: f64) -> Observation {
    for i in 0..70 {
        let (lp, _) = env.leg_pose().unwrap();
        let top = lp[2] + LEG_HALF_LENGTH;
        let z = if i < 40 { top + 0.03 } else { top - 0.015 };
        let grip = if i < 60 { -1.0 } else { 1.0 };
        obs = drive(
            env,
            &obs,
            Vector3::new(lp[0], lp[1], z),
            top_down(yaw),
            grip,
        );
    }
    assert!(
        obs.proprio[15] < 0.0355,
        "grasp failed: width {}",
        obs.proprio[15]
    );
    obs
}

/// Turns the grasped leg clockwise until the tool yaw reaches `to` (at most 80 steps).
fn turn_to(env: &mut FurnitureOneLeg, mut obs: Observation, to: f64) -> Observation {
    for _ in 0..80 {
        let yaw = tool_yaw(&obs);
        if yaw <= to || env.is_success().unwrap() {
            break;
        }
        let (lp, _) = env.leg_pose().unwrap();
        let z = lp[2] + LEG_HALF_LENGTH - 0.018;
        obs = drive(
            env,
            &obs,
            Vector3::new(lp[0], lp[1], z),
            top_down(yaw - 0.35),
            1.0,
        );
    }
    obs
}

#[test]
fn gravity_neither_screws_nor_unscrews_a_released_leg() {
    let mut env = FurnitureOneLeg::new().unwrap();
    let plate = seated_plate();
    // Dropped 1 mm above its landing height (one pitch above flush at twist 0).
    env.reset_with_parts(plate, leg_in_hole(&plate, PITCH + 0.001, 0.0))
        .unwrap();
    for _ in 0..10 {
        env.step(&still(-1.0)).unwrap();
    }
    let t0 = env.thread_state(TARGET_HOLE).unwrap();
    assert!((t0.h - PITCH).abs() < 0.001, "landed at {}", t0.h);
    for _ in 0..40 {
        env.step(&still(-1.0)).unwrap();
    }
    let t1 = env.thread_state(TARGET_HOLE).unwrap();
    // Two seconds alone: well under a millimetre of travel.
    assert!((t1.h - t0.h).abs() < 0.0005, "{} -> {}", t0.h, t1.h);
}

#[test]
fn a_half_turn_lowers_the_leg_half_a_pitch_and_pushing_does_not() {
    let mut env = FurnitureOneLeg::new().unwrap();
    let plate = seated_plate();
    let obs = env
        .reset_with_parts(plate, leg_in_hole(&plate, PITCH, 0.0))
        .unwrap();
    let obs = grasp_top(&mut env, obs, PI);
    let t0 = env.thread_state(TARGET_HOLE).unwrap();
    // Pushing straight down with the largest action for a second (the tool held top-down)
    // does not seat it.
    let mut o = obs;
    for _ in 0..20 {
        let p = &o.proprio;
        let down = Vector3::new(p[0], p[1], p[2] - 0.025);
        o = drive(&mut env, &o, down, top_down(PI), 1.0);
    }
    let t1 = env.thread_state(TARGET_HOLE).unwrap();
    assert!(t0.h - t1.h < 0.001, "pushed down {} m", t0.h - t1.h);
    // From a fresh grasp, half a turn clockwise (yaw π → 0) lowers it by about half a pitch.
    let o = env
        .reset_with_parts(plate, leg_in_hole(&plate, PITCH, 0.0))
        .unwrap();
    let o = grasp_top(&mut env, o, PI);
    let t1 = env.thread_state(TARGET_HOLE).unwrap();
    let o = turn_to(&mut env, o, 0.05);
    for _ in 0..5 {
        let (lp, _) = env.leg_pose().unwrap();
        let z = lp[2] + LEG_HALF_LENGTH - 0.015;
        drive(
            &mut env,
            &o,
            Vector3::new(lp[0], lp[1], z),
            top_down(tool_yaw(&o)),
            1.0,
        );
    }
    let t2 = env.thread_state(TARGET_HOLE).unwrap();
    let turned = (t2.theta - t1.theta).rem_euclid(2.0 * PI) - 2.0 * PI;
    assert!((turned + PI).abs() < 0.35, "turned {turned} rad");
    // Tolerance 1.5 mm: on the thread's top turn no ridge lies above the stud yet, so the
    // turning grasp can lift it off its flank by up to about a millimetre.
    let dropped = t1.h - t2.h;
    assert!(
        (dropped - PITCH * (-turned) / (2.0 * PI)).abs() < 0.0015,
        "dropped {dropped} m for {turned} rad"
    );
    assert!(
        (dropped - PITCH / 2.0).abs() < 0.0015,
        "dropped {dropped} m"
    );
}

#[test]
fn two_regrasped_half_turns_screw_the_leg_home() {
    let mut env = FurnitureOneLeg::new().unwrap();
    let plate = seated_plate();
    let mut obs = env
        .reset_with_parts(plate, leg_in_hole(&plate, PITCH, 0.0))
        .unwrap();
    for half_turn in 0..2 {
        obs = grasp_top(&mut env, obs, PI);
        obs = turn_to(&mut env, obs, 0.05);
        if env.is_success().unwrap() {
            assert_eq!(half_turn, 1, "seated after one half-turn");
            break;
        }
        // Release, rise and turn back.
        for i in 0..40 {
            let (lp, _) = env.leg_pose().unwrap();
            let top = lp[2] + LEG_HALF_LENGTH;
            let yaw = if i < 10 {
                tool_yaw(&obs)
            } else {
                (tool_yaw(&obs) + 1.0).min(PI)
            };
            obs = drive(
                &mut env,
                &obs,
                Vector3::new(lp[0], lp[1], top + 0.03),
                top_down(yaw),
                -1.0,
            );
        }
    }
    let t = env.thread_state(TARGET_HOLE).unwrap();
    assert!(
        env.is_success().unwrap(),
        "not home: h {} twist {}",
        t.h,
        t.theta
    );
}
