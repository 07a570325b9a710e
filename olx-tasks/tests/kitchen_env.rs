//! Kitchen against MuJoCo: the model (file and embedded copy agree, the original's kinematics
//! and handle positions), the scene at rest, the knob→burner and switch→light couplings, seeded
//! resets and plans, the success test, the velocity-action integration, bad actions and
//! snapshots.

use olx_core::env::{Env, EnvError};
use olx_core::mj::{Data, Model};
use olx_tasks::kitchen::subtask::{GOAL_THRESHOLD, NUM_SUBTASKS};
use olx_tasks::kitchen::{
    is_success, layout, load_model, position_targets, Kitchen, KitchenConfig, KitchenNoise, Plan,
    Subtask, SubtaskSet, RESET_ARM_QPOS,
};

const MODEL_PATH: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../models/kitchen.xml");

/// The original's end-effector pose at the reset configuration (research notes §5.3).
const HOME_EE_POS: [f64; 3] = [-0.432, 0.119, 2.025];
const HOME_EE_ROT: [f64; 9] = [
    -0.036, 0.997, 0.073, -0.049, -0.075, 0.996, 0.998, 0.032, 0.052,
];

fn dist(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).powi(2))
        .sum::<f64>()
        .sqrt()
}

fn quiet_env() -> Kitchen {
    let config = KitchenConfig::default().with_noise(KitchenNoise::none());
    Kitchen::with_model(config, load_model().unwrap()).unwrap()
}

fn home_qpos() -> Vec<f64> {
    let model = load_model().unwrap();
    let mut data = Data::new(&model).unwrap();
    data.reset_keyframe("home").unwrap();
    data.qpos().to_vec()
}

#[test]
fn model_compiles_with_the_originals_layout_and_kinematics() {
    let file = Model::from_xml_path(MODEL_PATH).expect("kitchen.xml loads from disk");
    assert!(file.warnings().is_empty(), "{:?}", file.warnings());
    let model = load_model().unwrap();
    for m in [&file, &*model] {
        assert_eq!((m.nq(), m.nv(), m.nu()), (30, 29, 9));
        assert_eq!(m.timestep(), 0.002);
        for cam in ["scene_cam", "left_cap", "wrist"] {
            m.camera(cam).unwrap();
        }
    }
    // qpos addresses of the original's layout.
    for (name, adr) in [
        ("knob_Joint_1", 9),
        ("bottom_left_burner", 12),
        ("knob_Joint_4", 15),
        ("light_switch", 17),
        ("light_joint", 18),
        ("slide_cabinet", 19),
        ("right_hinge_cabinet", 21),
        ("microwave", 22),
        ("kettle", 23),
    ] {
        assert_eq!(
            model.joint_qposadr(model.joint(name).unwrap()).unwrap(),
            adr,
            "{name}"
        );
    }
    // The original's joint ranges.
    for (name, range) in [
        ("knob_Joint_2", [-1.57, 0.0]),
        ("light_switch", [-0.7, 0.0]),
        ("light_joint", [-0.05, 0.0]),
        ("slide_cabinet", [0.0, 0.44]),
        ("left_hinge_cabinet", [-1.57, 0.0]),
        ("right_hinge_cabinet", [0.0, 1.57]),
        ("microwave", [-2.094, 0.0]),
    ] {
        let r = model
            .joint_range(model.joint(name).unwrap())
            .unwrap()
            .unwrap();
        assert!(dist(&r, &range) < 1e-12, "{name}: {r:?}");
    }
    // The reset configuration puts the end effector where the original's does.
    let mut data = Data::new(&model).unwrap();
    data.reset_keyframe("home").unwrap();
    data.forward().unwrap();
    let site = model.site("end_effector").unwrap();
    let p = data.site_xpos(site).unwrap();
    assert!(dist(&p, &HOME_EE_POS) < 2e-3, "{p:?}");
    let r = data.site_xmat(site).unwrap();
    assert!(dist(&r, &HOME_EE_ROT) < 5e-3, "{r:?}");
    assert_eq!(&data.qpos()[..7], &RESET_ARM_QPOS);
    // Handles where the original's are (research notes §5.3, world frame).
    for (name, want) in [
        ("knob4_site", [-0.256, 0.64, 2.34]),
        ("light_site", [-0.3685, 0.616, 2.28]),
        ("slide_site", [-0.108, 0.607, 2.55]),
        ("hinge_site", [-0.526, 0.582, 2.45]),
    ] {
        let got = data.site_xpos(model.site(name).unwrap()).unwrap();
        assert!(dist(&got, &want) < 1e-3, "{name}: {got:?}");
    }
}

#[test]
fn scene_holds_still_at_reset() {
    let model = load_model().unwrap();
    let mut data = Data::new(&model).unwrap();
    data.reset_keyframe("home").unwrap();
    let q0 = data.qpos().to_vec();
    for _ in 0..500 {
        data.step().unwrap();
    }
    let q = data.qpos();
    // Objects do not move (the kettle settles by less than a millimetre).
    assert!(dist(&q[9..30], &q0[9..30]) < 1e-3, "{:?}", &q[9..30]);
    // The servos hold the arm against gravity within their stiffness (sag < 0.03 rad).
    assert!(dist(&q[..7], &q0[..7]) < 0.03, "{:?}", &q[..7]);
    assert!(data.warnings().is_empty(), "{:?}", data.warnings());

    // Through the env, without noise: zero actions leave every object where it was.
    let mut env = quiet_env();
    env.reset(0).unwrap();
    for _ in 0..10 {
        let s = env.step(&[0.0; 9]).unwrap();
        assert!(s.failure.is_none() && !s.done, "{s:?}");
    }
    let q = env.data().qpos();
    assert!(dist(&q[9..30], &q0[9..30]) < 1e-3, "{:?}", &q[9..30]);
}

#[test]
fn knobs_drive_their_burners_and_the_switch_drives_the_light() {
    let model = load_model().unwrap();
    let mut data = Data::new(&model).unwrap();
    data.reset_keyframe("home").unwrap();
    // Torque on each knob (knob qpos 9, 11, 13, 15; its burner the next entry) and on the
    // switch (17, light 18), for half a second.
    // (Every joint before the kettle has one dof: dof index = qpos index.)
    let knobs = [9, 11, 13, 15];
    for &k in &knobs {
        data.qfrc_applied_mut()[k] = -1.0;
    }
    data.qfrc_applied_mut()[17] = -2.0;
    for _ in 0..250 {
        data.step().unwrap();
    }
    // Then let go: damping stops the joints, and the ratios hold at rest.
    data.qfrc_applied_mut().fill(0.0);
    for _ in 0..250 {
        data.step().unwrap();
    }
    let q = data.qpos();
    for &k in &knobs {
        assert!(q[k] < -0.2, "knob qpos[{k}] = {}", q[k]);
        let ratio = q[k + 1] / q[k];
        assert!(
            (ratio - 1.0 / 174.0).abs() < 0.01 / 174.0,
            "burner/knob = {ratio}"
        );
    }
    assert!(q[17] < -0.2, "switch {}", q[17]);
    let ratio = q[18] / q[17];
    assert!(
        (ratio - 1.0 / 14.0).abs() < 0.01 / 14.0,
        "light/switch = {ratio}"
    );
}

#[test]
fn resets_and_plans_are_deterministic_per_seed() {
    let mut a = Kitchen::new().unwrap();
    let mut b = Kitchen::new().unwrap();
    for seed in [0, 1, 2, 99] {
        let oa = a.reset(seed).unwrap();
        let ob = b.reset(seed).unwrap();
        assert_eq!(oa, ob);
        let plan = Plan::from_one_hot(&oa.privileged[layout::PLAN]).unwrap();
        assert_eq!(plan, a.plan());
        assert_eq!(plan, Plan::sample(seed));
        let mut ids: Vec<usize> = plan.tasks().iter().map(|t| t.id()).collect();
        ids.sort();
        ids.dedup();
        assert_eq!(ids.len(), 4, "{plan:?}");
        // The stage starts at the plan's first subtask; nothing is achieved.
        let stage = &oa.privileged[layout::STAGE];
        assert_eq!(stage[plan.tasks()[0].id()], 1.0);
        assert_eq!(stage.iter().sum::<f64>(), 1.0);
        assert!(oa.privileged[layout::ACHIEVED].iter().all(|&f| f == 0.0));
        // The same steps give the same observations.
        for _ in 0..3 {
            let sa = a.step(&[0.3; 9]).unwrap();
            let sb = b.step(&[0.3; 9]).unwrap();
            assert_eq!(sa, sb);
        }
    }
    // Different seeds: different noise, and (over a few seeds) different plans.
    let o1 = a.reset(1).unwrap();
    let o2 = a.reset(2).unwrap();
    assert_ne!(o1.proprio, o2.proprio);
    let plans: std::collections::HashSet<Plan> = (0..20).map(Plan::sample).collect();
    assert!(plans.len() > 10, "{} distinct plans", plans.len());
}

#[test]
fn observation_noise_is_uniform_within_its_amplitude() {
    let mut env = Kitchen::new().unwrap();
    let obs = env.reset(5).unwrap();
    let q = &obs.privileged[layout::QPOS];
    for (p, t) in obs.proprio.iter().zip(q) {
        let e = p - t;
        assert!(e.abs() <= 0.01 && e != 0.0, "robot noise {e}");
    }
    for i in 0..21 {
        let e = obs.privileged[layout::OBJ_NOISY][i] - q[9 + i];
        assert!(e.abs() <= 0.0005, "object noise {e}");
    }
    // `observation()` repeats the step's observation exactly.
    let s = env.step(&[0.0; 9]).unwrap();
    assert_eq!(env.observation().unwrap(), s.obs);
}

#[test]
fn success_counts_four_distinct_goals_within_threshold() {
    let home = home_qpos();
    assert!(SubtaskSet::done_in(&home).is_empty());
    let mut q = home.clone();
    let set = |q: &mut Vec<f64>, t: Subtask, offset: f64| {
        for (k, (&i, g)) in t.qpos_indices().iter().zip(t.goal()).enumerate() {
            q[i] = g + if k == 0 { offset } else { 0.0 };
        }
    };
    // Each subtask at its goal (or 0.29 from it) counts, 0.31 from it does not.
    for t in Subtask::ALL {
        let mut one = home.clone();
        set(&mut one, t, 0.0);
        assert_eq!(SubtaskSet::done_in(&one).len(), 1, "{t:?}");
        assert!(SubtaskSet::done_in(&one).contains(t));
        set(&mut one, t, GOAL_THRESHOLD - 0.01);
        assert!(t.is_done(&one), "{t:?} 0.29 away");
        set(&mut one, t, GOAL_THRESHOLD + 0.01);
        assert!(!t.is_done(&one), "{t:?} 0.31 away");
    }
    for (n, t) in [
        Subtask::Microwave,
        Subtask::Slide,
        Subtask::Light,
        Subtask::Hinge,
    ]
    .into_iter()
    .enumerate()
    {
        set(&mut q, t, 0.0);
        let done = SubtaskSet::done_in(&q);
        assert_eq!(done.len(), n + 1);
        assert_eq!(is_success(done), n + 1 >= 4);
    }

    // Through the env: a state with three goals met is no success; with four it is, after
    // any step, whatever the plan.
    let plan = Plan::new([
        Subtask::Kettle,
        Subtask::TopKnob,
        Subtask::BottomKnob,
        Subtask::Microwave,
    ])
    .unwrap();
    let mut env = quiet_env();
    let mut three = home.clone();
    for t in [Subtask::Slide, Subtask::Light, Subtask::Hinge] {
        set(&mut three, t, 0.0);
    }
    env.reset_with(0, plan, &three).unwrap();
    assert!(!env.is_success() && env.achieved().len() == 3);
    let s = env.step(&[0.0; 9]).unwrap();
    assert!(!s.success && !s.done);
    env.reset_with(0, plan, &q).unwrap();
    let s = env.step(&[0.0; 9]).unwrap();
    assert!(s.success && s.done && !s.truncated);
    let flags = &s.obs.privileged[layout::ACHIEVED];
    assert_eq!(flags.iter().sum::<f64>(), 4.0);
    assert_eq!(flags.len(), NUM_SUBTASKS);
}

#[test]
fn the_stage_advances_when_its_subtask_is_done_and_the_arm_is_home() {
    let plan = Plan::new([
        Subtask::Light,
        Subtask::Slide,
        Subtask::Kettle,
        Subtask::Hinge,
    ])
    .unwrap();
    let mut q = home_qpos();
    q[17] = -0.69;
    q[18] = -0.69 / 14.0;
    let mut env = quiet_env();
    // Arm home, light done: the stage is already the slide.
    env.reset_with(0, plan, &q).unwrap();
    assert_eq!(env.current_subtask(), Some(Subtask::Slide));
    // Arm away: the stage stays at the light until the arm is back.
    q[0] += 0.2;
    env.reset_with(0, plan, &q).unwrap();
    assert_eq!(env.current_subtask(), Some(Subtask::Light));
}

#[test]
fn a_constant_action_integrates_from_the_observed_positions() {
    let mut env = Kitchen::new().unwrap();
    let mut obs = env.reset(3).unwrap();
    let mut a = [0.0; 9];
    a[0] = 0.5;
    a[3] = -0.25;
    for _ in 0..5 {
        let observed: [f64; 9] = obs.proprio.clone().try_into().unwrap();
        let q_before = env.data().qpos()[..9].to_vec();
        let s = env.step(&a).unwrap();
        // The targets are the observed positions plus 2a·0.08, exactly.
        let want = position_targets(&observed, &a, 2.0, 10.0, 0.08);
        assert!((want[0] - observed[0] - 0.08).abs() < 1e-12);
        assert!((want[3] - observed[3] + 0.04).abs() < 1e-12);
        assert_eq!(env.data().ctrl(), &want);
        // The servos (time constant damping/kp = 0.115 s) cover about half of it in 0.08 s.
        let moved = env.data().qpos()[0] - q_before[0];
        assert!(moved > 0.02 && moved < 0.08, "joint 1 moved {moved}");
        obs = s.obs;
    }
    // Targets stay within the servo bounds.
    let t = position_targets(&[2.96; 9], &[1.0; 9], 2.0, 10.0, 0.08);
    assert_eq!(t[0], 2.9671);
    assert_eq!(t[7], 0.04);
}

#[test]
fn bad_actions_error_without_changing_state() {
    let mut env = Kitchen::new().unwrap();
    assert!(matches!(env.step(&[0.0; 9]), Err(EnvError::NotReset)));
    env.reset(4).unwrap();
    env.step(&[0.1; 9]).unwrap();
    let before = env.snapshot().unwrap();
    assert!(matches!(
        env.step(&[0.0; 8]),
        Err(EnvError::ActionLength {
            expected: 9,
            got: 8
        })
    ));
    let mut nan = [0.0; 9];
    nan[4] = f64::NAN;
    assert!(matches!(
        env.step(&nan),
        Err(EnvError::NonFiniteAction { index: 4, .. })
    ));
    assert_eq!(env.snapshot().unwrap(), before);
    assert!(env.reset_with(0, Plan::sample(0), &[0.0; 5]).is_err());
}

#[test]
fn snapshot_restore_repeats_the_trajectory() {
    let model = load_model().unwrap();
    let mut env = Kitchen::with_model(KitchenConfig::default(), model.clone()).unwrap();
    env.reset(8).unwrap();
    for _ in 0..3 {
        env.step(&[0.2, -0.1, 0.3, 0.1, 0.0, -0.2, 0.1, -1.0, -1.0])
            .unwrap();
    }
    let snap = env.snapshot().unwrap();
    let a = [0.1, 0.4, -0.3, 0.2, 0.1, 0.0, -0.1, 1.0, 1.0];
    let s1 = env.step(&a).unwrap();
    let s2 = env.step(&a).unwrap();
    let mut other = Kitchen::with_model(KitchenConfig::default(), model.clone()).unwrap();
    other.reset(123).unwrap();
    let obs = other.restore(&snap).unwrap();
    assert_eq!(obs.privileged[layout::PLAN], Plan::sample(8).one_hot());
    assert_eq!(other.step(&a).unwrap(), s1);
    assert_eq!(other.step(&a).unwrap(), s2);
    // A foreign snapshot is refused.
    let mut bad = snap.clone();
    bad.task = vec![1.0];
    assert!(matches!(
        other.restore(&bad),
        Err(EnvError::ForeignState(_))
    ));
    assert!(Kitchen::with_model(
        KitchenConfig {
            substeps: 0,
            ..KitchenConfig::default()
        },
        model
    )
    .is_err());
}
