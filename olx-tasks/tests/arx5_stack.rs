//! The ARX-5 bimanual model and its control stack, each stage on its own and together.

use olx_core::control::{pose_error, Pose};
use olx_core::mj::Data;
use olx_tasks::arx5::{arm, load_model, BimanualStack, Side, StackConfig, ARM_ACTION_DIM};

fn home() -> (std::sync::Arc<olx_core::mj::Model>, Data) {
    let model = load_model().unwrap();
    let mut data = Data::new(&model).unwrap();
    data.reset_keyframe("home").unwrap();
    data.forward().unwrap();
    (model, data)
}

fn hold_action(stack: &BimanualStack) -> Vec<f64> {
    let mut a = vec![0.0; 2 * ARM_ACTION_DIM];
    a[6] = stack.target(Side::Left).1;
    a[13] = stack.target(Side::Right).1;
    a
}

#[test]
fn the_model_is_two_copies_of_the_arm_with_the_menagerie_masses() {
    let (model, data) = home();
    let left = arm(&model, Side::Left).unwrap();
    let right = arm(&model, Side::Right).unwrap();
    let l = left.state(&data).unwrap().pose;
    let r = right.state(&data).unwrap().pose;
    // The same arm, 0.6 m apart.
    let d = [
        l.pos[0] - r.pos[0],
        l.pos[1] - r.pos[1],
        l.pos[2] - r.pos[2],
    ];
    assert!(
        d[0].abs() < 1e-9 && (d[1] - 0.6).abs() < 1e-9 && d[2].abs() < 1e-9,
        "{d:?}"
    );
    assert!((l.pos[1] - 0.3).abs() < 0.05, "left tcp {:?}", l.pos);
    // In front of the base and above the table at home.
    assert!(l.pos[0] > 0.1 && l.pos[2] > 0.05, "left tcp {:?}", l.pos);
    // Joint limits from the Menagerie.
    assert_eq!(left.limits().q_min[1], 0.0);
    assert!((left.limits().q_max[3] - 1.7).abs() < 1e-12);
    // Link masses: the Menagerie's arm (links 1-8) weighs 3.467 kg.
    let body = |n: &str| model.body(n).unwrap();
    let mass: f64 = (1..=8)
        .map(|i| model.body_mass(body(&format!("left_link{i}"))).unwrap())
        .sum();
    assert!((mass - 3.467).abs() < 0.001, "{mass}");
    for cam in ["left_wrist", "right_wrist", "overhead"] {
        model.camera(cam).unwrap();
    }
}

fn drift(gravity_compensation: bool) -> f64 {
    let (model, mut data) = home();
    let cfg = StackConfig {
        gravity_compensation,
        ..StackConfig::default()
    };
    let mut stack = BimanualStack::new(&model, cfg).unwrap();
    stack.reset(&data).unwrap();
    let start = stack.tcp_pose(&data, Side::Left).unwrap();
    let hold = hold_action(&stack);
    for _ in 0..10 {
        stack.command(&data, &hold).unwrap();
        stack.run_period(&mut data).unwrap();
    }
    data.forward().unwrap();
    let end = stack.tcp_pose(&data, Side::Left).unwrap();
    pose_error(&start, &end).unwrap().fixed_rows::<3>(0).norm()
}

#[test]
fn the_joint_servos_with_gravity_compensation_hold_the_pose() {
    let with = drift(true);
    let without = drift(false);
    assert!(with < 0.002, "drift with gravity compensation {with}");
    assert!(
        without > 3.0 * with && without > 0.005,
        "{without} vs {with}"
    );
}

#[test]
fn the_ik_takes_each_hand_to_its_target_within_the_joint_limits() {
    let (model, mut data) = home();
    let mut stack = BimanualStack::new(&model, StackConfig::default()).unwrap();
    stack.reset(&data).unwrap();
    // Left: 4 cm forward, 3 cm down, 0.3 rad about z; right: 5 cm to its side.
    let mut a = hold_action(&stack);
    a[..6].copy_from_slice(&[0.04, 0.0, -0.03, 0.0, 0.0, 0.3]);
    a[7..13].copy_from_slice(&[0.0, -0.05, 0.0, 0.0, 0.0, 0.0]);
    stack.command(&data, &a).unwrap();
    let hold = hold_action(&stack);
    let limits = *arm(&model, Side::Left).unwrap().limits();
    for _ in 0..15 {
        stack.run_period(&mut data).unwrap();
        for side in Side::BOTH {
            let q = stack.joint_targets(side);
            for (i, q) in q.iter().enumerate() {
                assert!(*q >= limits.q_min[i] - 1e-9 && *q <= limits.q_max[i] + 1e-9);
            }
        }
        stack.command(&data, &hold).unwrap();
    }
    data.forward().unwrap();
    for side in Side::BOTH {
        let (target, _) = stack.target(side);
        let e = pose_error(&stack.tcp_pose(&data, side).unwrap(), &target).unwrap();
        let (dp, dr) = (e.fixed_rows::<3>(0).norm(), e.fixed_rows::<3>(3).norm());
        assert!(dp < 0.003 && dr < 0.03, "{side:?}: {dp} m, {dr} rad");
    }
}

#[test]
fn ten_hz_targets_become_a_125_hz_stream_the_hands_follow() {
    let (model, mut data) = home();
    let mut stack = BimanualStack::new(&model, StackConfig::default()).unwrap();
    assert_eq!(stack.physics_per_action(), 50);
    stack.reset(&data).unwrap();
    let centre = stack.target(Side::Left).0;
    // A 3 cm circle in the horizontal plane, one lap in 2 s (20 actions).
    let mut worst: f64 = 0.0;
    let mut distinct_targets = Vec::new();
    for k in 0..40 {
        let phase = |k: usize| 2.0 * std::f64::consts::PI * k as f64 / 20.0;
        // Away from the base: nearer to it, joint 2 reaches its lower limit.
        let point = |k: usize| [0.03 - 0.03 * phase(k).cos(), 0.03 * phase(k).sin(), 0.0];
        let (p1, p0) = (point(k + 1), point(k));
        let mut a = hold_action(&stack);
        a[..3].copy_from_slice(&[p1[0] - p0[0], p1[1] - p0[1], 0.0]);
        stack.command(&data, &a).unwrap();
        let mut seen: Vec<[f64; 6]> = Vec::new();
        for _ in 0..stack.physics_per_action() {
            stack.step(&mut data).unwrap();
            let q = stack.joint_targets(Side::Left);
            if seen.last() != Some(&q) {
                seen.push(q);
            }
        }
        distinct_targets.push(seen.len());
        data.forward().unwrap();
        if k >= 5 {
            let want: Pose = centre.offset(point(k + 1), [0.0; 3]).unwrap();
            let e = pose_error(&stack.tcp_pose(&data, Side::Left).unwrap(), &want).unwrap();
            worst = worst.max(e.fixed_rows::<3>(0).norm());
        }
    }
    // 12 or 13 IK ticks per 100 ms action.
    assert!(
        distinct_targets.iter().all(|&n| (12..=13).contains(&n)),
        "{distinct_targets:?}"
    );
    // Measured: at most 4.7 mm at 9.4 cm/s.
    assert!(worst < 0.007, "worst tracking error {worst} m");
}

#[test]
fn the_gripper_goes_to_the_commanded_gap_and_bad_actions_are_named() {
    let (model, mut data) = home();
    let mut stack = BimanualStack::new(&model, StackConfig::default()).unwrap();
    stack.reset(&data).unwrap();
    let mut a = hold_action(&stack);
    a[6] = 0.02;
    for _ in 0..10 {
        stack.command(&data, &a).unwrap();
        stack.run_period(&mut data).unwrap();
    }
    let j7 = model.joint("left_joint7").unwrap();
    let j8 = model.joint("left_joint8").unwrap();
    let gap = data.joint_qpos(j7).unwrap()[0] - data.joint_qpos(j8).unwrap()[0];
    assert!((gap - 0.02).abs() < 0.003, "gap {gap}");
    let e = stack.command(&data, &[0.0; 13]).unwrap_err();
    assert!(e.to_string().contains("expected 14"), "{e}");
    let mut bad = hold_action(&stack);
    bad[3] = f64::NAN;
    assert!(stack.command(&data, &bad).is_err());
    let e = BimanualStack::new(
        &model,
        StackConfig {
            policy_hz: 30.0,
            ..StackConfig::default()
        },
    )
    .unwrap_err();
    assert!(e.to_string().contains("policy_hz"), "{e}");
}
