//! The Panda model and its controllers against MuJoCo physics: model facts, OSC closed form vs
//! QP, limits under large errors, reaching, differential IK, and the gripper.
// Index loops over joints and axes read like the formulas they check.
#![allow(clippy::needless_range_loop)]

use std::path::Path;
use std::sync::Arc;

use nalgebra::{SMatrix, SVector, Vector6};
use olx_core::control::{
    pose_error, Arm, ArmState, DiffIk, Gripper, GripperCommand, GripperConfig, IkConfig, Osc,
    OscConfig, OscPath, OscTarget, QpSettings,
};
use olx_core::mj::{Data, Model};

const MODELS: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../models");
/// The `home` keyframe of `models/panda.xml`, with the Menagerie's literal (rounded) values.
#[allow(clippy::approx_constant)]
const HOME: [f64; 7] = [0.0, 0.0, 0.0, -1.57079, 0.0, 1.57079, -0.7853];

fn panda() -> Arc<Model> {
    Arc::new(Model::from_xml_path(Path::new(MODELS).join("panda.xml")).expect("panda.xml loads"))
}

/// Data at the home keyframe with current kinematics.
fn home(model: &Arc<Model>) -> Data {
    let mut data = Data::new(model).unwrap();
    data.reset_keyframe("home").unwrap();
    data.forward().unwrap();
    data
}

fn tight() -> OscConfig {
    OscConfig {
        qp: QpSettings {
            tolerance: 1e-10,
            max_iter: 200,
        },
        ..OscConfig::default()
    }
}

/// One physics step with the OSC (and optionally the gripper) in the loop; returns the command.
fn osc_step(
    data: &mut Data,
    arm: &Arm<7>,
    osc: &Osc<7>,
    target: &OscTarget,
) -> olx_core::control::OscCommand<7> {
    data.step1().unwrap();
    let state = arm.state(data).unwrap();
    let cmd = osc.compute(&state, target).unwrap();
    arm.apply(data, &cmd.tau).unwrap();
    data.step2().unwrap();
    cmd
}

#[test]
fn panda_model_compiles_with_menagerie_numbers() {
    let model = panda();
    assert!(model.warnings().is_empty(), "{:?}", model.warnings());
    assert_eq!((model.nq(), model.nv(), model.nu()), (9, 9, 8));
    assert_eq!(model.timestep(), 0.002);
    let data = home(&model);
    let arm = Arm::panda(&model).unwrap();
    let s = arm.state(&data).unwrap();
    // TCP at home and the mass-matrix diagonal of the primitive Panda, against the numbers
    // measured on a primitive probe of the Menagerie kinematics and inertias (armature 0.1;
    // given to 3 significant digits).
    let want_tcp = [0.5545, 0.0, 0.5211];
    for k in 0..3 {
        assert!(
            (s.pose.pos[k] - want_tcp[k]).abs() < 1e-3,
            "{:?}",
            s.pose.pos
        );
    }
    let want_diag = [1.52, 2.79, 1.47, 1.06, 0.144, 0.154, 0.107];
    for k in 0..7 {
        let m = s.mass[(k, k)];
        assert!(
            (m - want_diag[k]).abs() < 0.01 * want_diag[k],
            "M[{k}][{k}] = {m}"
        );
    }
    // At home joints 1 and 3 share the vertical axis, so M00 − M22 is the inertia of links 1
    // and 2 about it: link1's izz plus link2's iyy (its y axis is vertical), COM offsets < 4 mm.
    let links12 = 0.009117 + 0.02811;
    let diff = s.mass[(0, 0)] - s.mass[(2, 2)];
    assert!(
        (diff - links12).abs() < 5e-4,
        "M00 - M22 = {diff}, want {links12}"
    );
    // The limits come from the MJCF: ranges and motor ctrlranges.
    let lim = arm.limits();
    assert_eq!(lim.tau_max, [87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0]);
    assert_eq!(lim.tau_min[4], -12.0);
    assert_eq!((lim.q_min[3], lim.q_max[3]), (-3.0718, -0.0698));
    assert_eq!((lim.q_min[5], lim.q_max[5]), (-0.0175, 3.7525));
    for name in ["wrist", "front"] {
        model.camera(name).unwrap();
    }
}

#[test]
fn gravity_compensation_holds_home_and_zero_torque_falls() {
    let model = panda();
    let arm = Arm::panda(&model).unwrap();
    // τ = h (bias forces) holds the arm: it only drifts by the neglected finger coupling.
    let mut data = home(&model);
    for _ in 0..1000 {
        data.step1().unwrap();
        let s = arm.state(&data).unwrap();
        arm.apply(&mut data, &s.bias.into()).unwrap();
        data.step2().unwrap();
    }
    let q = &data.qpos()[..7];
    let drift = q
        .iter()
        .zip(HOME)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max);
    assert!(drift < 1e-3, "drift {drift} rad, q = {q:?}");
    assert!(data.warnings().is_empty(), "{:?}", data.warnings());
    // With zero torque the same arm sags under gravity: the motors really carry it.
    let mut data = home(&model);
    for _ in 0..250 {
        data.step().unwrap();
    }
    let sag = (data.qpos()[1] - HOME[1]).abs();
    assert!(sag > 0.05, "joint 2 moved only {sag} rad without torque");
}

#[test]
fn robot_include_works_in_another_scene() {
    let scene = r#"<mujoco model="table_scene">
      <compiler angle="radian" autolimits="true"/>
      <option timestep="0.002" integrator="implicit"/>
      <include file="panda_robot.xml"/>
      <worldbody>
        <geom name="floor" type="plane" size="1 1 0.05"/>
        <body name="cube" pos="0.5 0 0.02"><freejoint/>
          <geom type="box" size="0.02 0.02 0.02" mass="0.1"/></body>
      </worldbody>
    </mujoco>"#;
    let model = Arc::new(Model::from_xml_str(scene, Some(Path::new(MODELS))).unwrap());
    assert_eq!((model.nq(), model.nu()), (9 + 7, 8));
    let arm = Arm::panda(&model).unwrap();
    let mut data = Data::new(&model).unwrap();
    data.forward().unwrap();
    let s = arm.state(&data).unwrap();
    assert_eq!(s.q.len(), 7);
    data.step().unwrap();
}

#[test]
fn qp_equals_closed_form_when_no_limit_binds() {
    let model = panda();
    let arm = Arm::panda(&model).unwrap();
    let osc = Osc::new(tight(), *arm.limits(), HOME).unwrap();
    let mut data = home(&model);
    // A moving arm (nonzero q̇ exercises the damping and bias terms).
    let qvel = [0.1, -0.2, 0.15, 0.1, -0.3, 0.2, 0.25, 0.0, 0.0];
    data.set_qvel(&qvel).unwrap();
    data.forward().unwrap();
    let state = arm.state(&data).unwrap();
    let mut checked = 0;
    for (dpos, drot) in [
        ([0.02, 0.0, 0.0], [0.0, 0.0, 0.0]),
        ([0.0, -0.01, 0.015], [0.05, 0.0, -0.03]),
        ([-0.01, 0.01, -0.01], [0.0, 0.08, 0.0]),
    ] {
        let target = OscTarget::hold(state.pose.offset(dpos, drot).unwrap());
        let cf = osc.closed_form(&state, &target).unwrap();
        assert!(osc.within_limits(&state, &cf), "limits bind: {:?}", cf.tau);
        let qp = osc.solve_qp(&state, &target).unwrap();
        assert!(matches!(
            qp.path,
            OscPath::Qp {
                joint_limits_relaxed: false,
                ..
            }
        ));
        for i in 0..7 {
            assert!(
                (qp.tau[i] - cf.tau[i]).abs() < 1e-6,
                "tau[{i}]: qp {} vs closed form {}",
                qp.tau[i],
                cf.tau[i]
            );
        }
        // The closed form achieves the task acceleration exactly.
        let jqdd = state.jac * SVector::<f64, 7>::from(cf.qacc);
        for k in 0..6 {
            assert!((jqdd[k] - cf.task_accel[k]).abs() < 1e-8);
        }
        // And the fast path returns it.
        assert_eq!(
            osc.compute(&state, &target).unwrap().path,
            OscPath::ClosedForm
        );
        checked += 1;
    }
    assert_eq!(checked, 3);
}

/// Home with joint 4 (upper limit -0.0698) 0.08 rad from its limit and moving toward it.
fn state_near_elbow_limit(model: &Arc<Model>, arm: &Arm<7>) -> (Data, ArmState<7>) {
    let mut data = home(model);
    let mut qpos = data.qpos().to_vec();
    qpos[3] = -0.15;
    data.set_qpos(&qpos).unwrap();
    let mut qvel = vec![0.0; 9];
    qvel[3] = 0.8;
    data.set_qvel(&qvel).unwrap();
    data.forward().unwrap();
    let state = arm.state(&data).unwrap();
    (data, state)
}

#[test]
fn qp_respects_torque_and_joint_limits_under_large_error() {
    let model = panda();
    let arm = Arm::panda(&model).unwrap();
    let lim = *arm.limits();
    let cfg = tight();
    let osc = Osc::new(cfg.clone(), lim, HOME).unwrap();
    let (_data, state) = state_near_elbow_limit(&model, &arm);
    // 60 cm forward and down, and a quarter turn: far beyond what the torques allow.
    let target = OscTarget::hold(
        state
            .pose
            .offset([0.4, 0.3, -0.3], [0.0, 0.0, 1.5])
            .unwrap(),
    );
    let cf = osc.closed_form(&state, &target).unwrap();
    let cf_over = (0..7).any(|i| cf.tau[i].abs() > lim.tau_max[i]);
    assert!(cf_over, "closed form within torque limits: {:?}", cf.tau);
    let bounds = osc.accel_bounds(&state);
    let cf_limit = (0..7).any(|i| cf.qacc[i] > bounds.upper[i] || cf.qacc[i] < bounds.lower[i]);
    assert!(
        cf_limit,
        "closed form respects the joint-limit bounds: {:?}",
        cf.qacc
    );

    let cmd = osc.compute(&state, &target).unwrap();
    assert!(
        matches!(
            cmd.path,
            OscPath::Qp {
                joint_limits_relaxed: false,
                ..
            }
        ),
        "{:?}",
        cmd.path
    );
    let t = cfg.limit_horizon;
    for i in 0..7 {
        assert!(
            cmd.tau[i] <= lim.tau_max[i] && cmd.tau[i] >= lim.tau_min[i],
            "tau[{i}] = {}",
            cmd.tau[i]
        );
        let q_t = state.q[i] + state.qd[i] * t + 0.5 * cmd.qacc[i] * t * t;
        assert!(
            q_t <= lim.q_max[i] - cfg.limit_margin + 1e-6,
            "joint {i} at {q_t}"
        );
        assert!(
            q_t >= lim.q_min[i] + cfg.limit_margin - 1e-6,
            "joint {i} at {q_t}"
        );
        let qd_t = state.qd[i] + cmd.qacc[i] * t;
        assert!(qd_t.abs() <= lim.qd_max[i] + 1e-6, "joint {i} speed {qd_t}");
    }
    // The torques are those of the returned accelerations (up to the clamp at the solver
    // tolerance).
    let tau = state.mass * SVector::<f64, 7>::from(cmd.qacc) + state.bias;
    for i in 0..7 {
        assert!(
            (tau[i] - cmd.tau[i]).abs() < 1e-5,
            "{} vs {}",
            tau[i],
            cmd.tau[i]
        );
    }
    // The elbow is braked: it must decelerate toward its limit.
    assert!(
        cmd.qacc[3] < 0.0,
        "joint 4 accelerates toward its limit: {}",
        cmd.qacc[3]
    );
}

#[test]
fn joint_limit_rows_are_relaxed_when_the_torques_cannot_brake_in_time() {
    let model = panda();
    let arm = Arm::panda(&model).unwrap();
    let lim = *arm.limits();
    let cfg = tight();
    let osc = Osc::new(cfg.clone(), lim, HOME).unwrap();
    // Joint 1 inside its margin and rushing toward its limit at its speed limit: stopping
    // within the horizon would need more torque than joint 1 has.
    let mut data = home(&model);
    let mut qpos = data.qpos().to_vec();
    qpos[0] = lim.q_max[0] - 0.005;
    data.set_qpos(&qpos).unwrap();
    let mut qvel = vec![0.0; 9];
    qvel[0] = lim.qd_max[0];
    data.set_qvel(&qvel).unwrap();
    data.forward().unwrap();
    let state = arm.state(&data).unwrap();
    let bounds = osc.accel_bounds(&state);
    // The bound asks for far more deceleration than the motor gives: M00 · bound is beyond
    // twice -87 N·m.
    let needed = state.mass[(0, 0)] * bounds.upper[0];
    assert!(needed < 2.0 * lim.tau_min[0], "needs only {needed} N·m");
    let cmd = osc.compute(&state, &OscTarget::hold(state.pose)).unwrap();
    assert!(
        matches!(
            cmd.path,
            OscPath::Qp {
                joint_limits_relaxed: true,
                ..
            }
        ),
        "{:?}",
        cmd.path
    );
    for i in 0..7 {
        assert!(cmd.tau[i] <= lim.tau_max[i] && cmd.tau[i] >= lim.tau_min[i]);
    }
    // Still braking as hard as it can.
    assert!(cmd.tau[0] < 0.5 * lim.tau_min[0], "tau[0] = {}", cmd.tau[0]);
}

#[test]
fn large_error_simulation_stays_within_torque_and_joint_limits() {
    let model = panda();
    let arm = Arm::panda(&model).unwrap();
    let lim = *arm.limits();
    let osc = Osc::new(OscConfig::default(), lim, HOME).unwrap();
    let (mut data, state) = state_near_elbow_limit(&model, &arm);
    let target = OscTarget::hold(
        state
            .pose
            .offset([0.4, 0.3, -0.3], [0.0, 0.0, 1.5])
            .unwrap(),
    );
    let mut qp_steps = 0;
    for _ in 0..1000 {
        let cmd = osc_step(&mut data, &arm, &osc, &target);
        if matches!(cmd.path, OscPath::Qp { .. }) {
            qp_steps += 1;
        }
        for i in 0..7 {
            assert!(cmd.tau[i].abs() <= lim.tau_max[i], "tau {:?}", cmd.tau);
        }
        let q = &data.qpos()[..7];
        for i in 0..7 {
            assert!(
                q[i] > lim.q_min[i] && q[i] < lim.q_max[i],
                "joint {i} at {}",
                q[i]
            );
        }
    }
    assert!(qp_steps > 10, "the QP ran on only {qp_steps} steps");
    assert!(data.warnings().is_empty(), "{:?}", data.warnings());
}

#[test]
fn osc_reaches_a_target_10_cm_away() {
    let model = panda();
    let arm = Arm::panda(&model).unwrap();
    let osc = Osc::new(OscConfig::default(), *arm.limits(), HOME).unwrap();
    let mut data = home(&model);
    let start = arm.state(&data).unwrap().pose;
    let target = OscTarget::hold(start.offset([0.06, 0.0, -0.08], [0.0; 3]).unwrap());
    let initial = pose_error(&start, &target.pose).unwrap();
    assert!((initial.fixed_rows::<3>(0).norm() - 0.1).abs() < 1e-12);
    let mut qp_steps = 0;
    let mut settled_at = None;
    for i in 0..1500 {
        let cmd = osc_step(&mut data, &arm, &osc, &target);
        qp_steps += usize::from(cmd.path != OscPath::ClosedForm);
        let e = pose_error(&arm.state(&data).unwrap().pose, &target.pose).unwrap();
        match (e.fixed_rows::<3>(0).norm() < 0.005, settled_at) {
            (true, None) => settled_at = Some(i),
            (false, Some(_)) => settled_at = None,
            _ => {}
        }
    }
    eprintln!(
        "reach: within 5 mm for good after {:?} s, QP on {qp_steps} of 1500 steps",
        settled_at.map(|i| i as f64 * model.timestep())
    );
    data.forward().unwrap();
    let e = pose_error(&arm.state(&data).unwrap().pose, &target.pose).unwrap();
    let (pos_err, rot_err) = (e.fixed_rows::<3>(0).norm(), e.fixed_rows::<3>(3).norm());
    assert!(pos_err < 0.005, "position error {pos_err} m after 3 s");
    assert!(rot_err < 0.02, "orientation error {rot_err} rad after 3 s");
    eprintln!("reach: final errors {pos_err:.2e} m, {rot_err:.2e} rad");
    assert!(data.warnings().is_empty(), "{:?}", data.warnings());
}

fn ik_setup() -> (Arc<Model>, Arm<7>, Data) {
    let model = panda();
    let arm = Arm::panda(&model).unwrap();
    let data = home(&model);
    (model, arm, data)
}

#[test]
fn ik_matches_damped_pseudo_inverse_when_unconstrained() {
    let (_m, arm, data) = ik_setup();
    let cfg = IkConfig {
        qp: QpSettings {
            tolerance: 1e-10,
            max_iter: 200,
        },
        ..IkConfig::default()
    };
    let ik = DiffIk::new(cfg.clone(), *arm.limits()).unwrap();
    let s = arm.state(&data).unwrap();
    let twist = [0.05, -0.03, 0.02, 0.1, 0.0, -0.2];
    let v = Vector6::from(twist);
    let jjt =
        s.jac * s.jac.transpose() + SMatrix::<f64, 6, 6>::identity() * (cfg.damping * cfg.damping);
    let want = s.jac.transpose() * jjt.try_inverse().unwrap() * v;
    let q: [f64; 7] = s.q.into();
    for cmd in [
        ik.solve(&q, &s.jac, &twist).unwrap(),
        ik.solve_qp(&q, &s.jac, &twist).unwrap(),
    ] {
        for i in 0..7 {
            assert!(
                (cmd.qd[i] - want[i]).abs() < 1e-6,
                "{:?} vs {want:?}",
                cmd.qd
            );
            assert!((cmd.q_next[i] - (q[i] + cmd.qd[i] * cfg.dt)).abs() < 1e-15);
        }
        // It tracks the twist (the damping leaves a small residual).
        let got = s.jac * SVector::<f64, 7>::from(cmd.qd);
        assert!((got - v).norm() < 0.02 * v.norm(), "{got:?} vs {v:?}");
    }
    assert_eq!(ik.solve(&q, &s.jac, &twist).unwrap().qp_iterations, None);
}

#[test]
fn ik_respects_speed_and_position_limits() {
    let (_m, arm, data) = ik_setup();
    let lim = *arm.limits();
    let cfg = IkConfig::default();
    let ik = DiffIk::new(cfg.clone(), lim).unwrap();
    let s = arm.state(&data).unwrap();
    // A twist far beyond the joint speed limits.
    let fast = [2.0, 1.0, -1.5, 3.0, 0.0, 2.0];
    let mut q: [f64; 7] = s.q.into();
    let cmd = ik.solve(&q, &s.jac, &fast).unwrap();
    assert!(cmd.qp_iterations.is_some());
    for i in 0..7 {
        assert!(cmd.qd[i].abs() <= lim.qd_max[i] + 1e-12, "qd {:?}", cmd.qd);
    }
    // Near the elbow's upper limit, a twist that straightens the elbow is stopped at the margin.
    q[3] = lim.q_max[3] - cfg.limit_margin - 0.005;
    let unconstrained = DiffIk::new(
        IkConfig {
            limit_margin: 0.0,
            ..cfg.clone()
        },
        olx_core::control::ArmLimits {
            q_max: [10.0; 7],
            qd_max: [100.0; 7],
            ..lim
        },
    )
    .unwrap();
    let mut pushing = None;
    for twist in [
        [0.5, 0.0, 0.0, 0.0, 0.0, 0.0],
        [-0.5, 0.0, 0.0, 0.0, 0.0, 0.0],
        [0.0, 0.0, 0.5, 0.0, 0.0, 0.0],
        [0.0, 0.0, -0.5, 0.0, 0.0, 0.0],
    ] {
        if unconstrained.solve(&q, &s.jac, &twist).unwrap().q_next[3]
            > lim.q_max[3] - cfg.limit_margin
        {
            pushing = Some(twist);
            break;
        }
    }
    let twist = pushing.expect("one of the twists straightens the elbow");
    let cmd = ik.solve(&q, &s.jac, &twist).unwrap();
    assert!(cmd.qp_iterations.is_some());
    for i in 0..7 {
        assert!(
            cmd.q_next[i] <= lim.q_max[i] - cfg.limit_margin + 1e-9,
            "{:?}",
            cmd.q_next
        );
        assert!(
            cmd.q_next[i] >= lim.q_min[i] + cfg.limit_margin - 1e-9,
            "{:?}",
            cmd.q_next
        );
        assert!(cmd.qd[i].abs() <= lim.qd_max[i] + 1e-12);
    }
}

#[test]
fn ik_integrated_kinematically_follows_a_constant_twist() {
    let (_m, arm, mut data) = ik_setup();
    let ik = DiffIk::new(IkConfig::default(), *arm.limits()).unwrap();
    let start = arm.state(&data).unwrap().pose;
    let v = [0.0, 0.1, -0.05, 0.0, 0.0, 0.0];
    let steps = 50; // 0.4 s at 125 Hz
    for _ in 0..steps {
        let s = arm.state(&data).unwrap();
        let cmd = ik.solve(&s.q.into(), &s.jac, &v).unwrap();
        let mut qpos = data.qpos().to_vec();
        qpos[..7].copy_from_slice(&cmd.q_next);
        data.set_qpos(&qpos).unwrap();
        data.forward().unwrap();
    }
    let end = arm.state(&data).unwrap().pose;
    let t = steps as f64 * ik.config().dt;
    for k in 0..3 {
        let moved = end.pos[k] - start.pos[k];
        assert!(
            (moved - v[k] * t).abs() < 0.002,
            "axis {k}: moved {moved}, want {}",
            v[k] * t
        );
    }
    let rot = pose_error(&start, &end).unwrap().fixed_rows::<3>(3).norm();
    assert!(rot < 0.01, "rotated {rot} rad");
}

#[test]
fn gripper_closes_and_opens_to_commanded_widths() {
    let model = panda();
    let arm = Arm::panda(&model).unwrap();
    let osc = Osc::new(OscConfig::default(), *arm.limits(), HOME).unwrap();
    let mut gripper = Gripper::panda(&model, GripperConfig::default()).unwrap();
    let mut data = home(&model);
    let target = OscTarget::hold(arm.state(&data).unwrap().pose);
    assert!((gripper.width(&data).unwrap() - 0.08).abs() < 1e-12);
    let dt = model.timestep();
    let run = |data: &mut Data, gripper: &mut Gripper, cmd: GripperCommand, steps: usize| {
        for _ in 0..steps {
            data.step1().unwrap();
            let s = arm.state(data).unwrap();
            let c = osc.compute(&s, &target).unwrap();
            arm.apply(data, &c.tau).unwrap();
            gripper.control(data, cmd, dt).unwrap();
            data.step2().unwrap();
        }
        data.forward().unwrap();
        gripper.width(data).unwrap()
    };
    for want in [0.02, 0.065, 0.0, 0.04] {
        let w = run(&mut data, &mut gripper, GripperCommand::Width(want), 250);
        assert!((w - want).abs() < 1e-3, "width {w}, commanded {want}");
        let rate = gripper.width_rate(&data).unwrap();
        assert!(rate.abs() < 0.01, "still moving at {rate} m/s");
    }
    let w = run(&mut data, &mut gripper, GripperCommand::Open, 250);
    assert!(w > 0.079, "binary open reached only {w}");
    let w = run(&mut data, &mut gripper, GripperCommand::Close, 250);
    assert!(w < 0.001, "binary close reached only {w}");
    assert!(data.warnings().is_empty(), "{:?}", data.warnings());
}

#[test]
fn bad_inputs_are_typed_errors() {
    let model = panda();
    let arm = Arm::panda(&model).unwrap();
    let osc = Osc::new(OscConfig::default(), *arm.limits(), HOME).unwrap();
    let data = home(&model);
    let mut s = arm.state(&data).unwrap();
    let mut target = OscTarget::hold(s.pose);
    target.pose.pos[1] = f64::NAN;
    let err = osc.compute(&s, &target).unwrap_err();
    assert!(err.to_string().contains("NaN"), "{err}");
    s.qd[2] = f64::INFINITY;
    assert!(osc.compute(&s, &OscTarget::hold(s.pose)).is_err());
    let cfg = OscConfig {
        task_weight: 0.0,
        ..OscConfig::default()
    };
    assert!(Osc::new(cfg, *arm.limits(), HOME).is_err());
    assert!(Arm::<7>::new(
        &model,
        ["joint1", "joint2", "joint3", "joint4", "joint5", "joint6", "nope"],
        olx_core::control::arm::PANDA_ACTUATORS,
        "tcp",
        olx_core::control::PANDA_QD_MAX,
    )
    .is_err());
}
