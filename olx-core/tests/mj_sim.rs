//! Simulation through the safe wrapper: determinism, ids, checked writes, kinematics, state.

use std::sync::Arc;
use std::thread;

use olx_core::mj::{
    BodyId, Data, Error, JointId, KeyId, Model, ObjKind, RayFilter, SensorId, State,
};

/// A 3-hinge arm with a tip site, a free box on a floor, two motors, sensors and a keyframe.
const ARM: &str = r#"
<mujoco model="arm">
  <compiler autolimits="true" angle="radian"/>
  <option timestep="0.002"/>
  <worldbody>
    <geom name="floor" type="plane" size="2 2 0.1"/>
    <camera name="top" pos="0 0 3" fovy="50"/>
    <body name="link1" pos="0 0 0.5">
      <joint name="j1" type="hinge" axis="0 0 1" range="-2 2" damping="0.1"/>
      <geom name="g1" type="capsule" fromto="0 0 0 0.3 0 0" size="0.03"/>
      <body name="link2" pos="0.3 0 0">
        <joint name="j2" type="hinge" axis="0 1 0" damping="0.1"/>
        <geom name="g2" type="capsule" fromto="0 0 0 0.3 0 0" size="0.03"/>
        <body name="link3" pos="0.3 0 0">
          <joint name="j3" type="hinge" axis="1 0 0" damping="0.1"/>
          <geom name="g3" type="box" size="0.05 0.02 0.02" pos="0.05 0 0"/>
          <site name="tip" pos="0.1 0.02 0.03"/>
        </body>
      </body>
    </body>
    <body name="box" pos="0.5 0.5 0.2">
      <freejoint name="box_free"/>
      <geom name="box_geom" type="box" size="0.05 0.05 0.05" density="1000"/>
    </body>
  </worldbody>
  <actuator>
    <motor name="m1" joint="j1" ctrlrange="-1 1"/>
    <motor name="m2" joint="j2"/>
  </actuator>
  <sensor>
    <jointpos name="j1_pos" joint="j1"/>
    <framepos name="tip_pos" objtype="site" objname="tip"/>
  </sensor>
  <keyframe>
    <key name="bent" qpos="0.5 0.3 -0.2 0.5 0.5 0.2 1 0 0 0"/>
  </keyframe>
</mujoco>"#;

fn arm() -> Arc<Model> {
    Arc::new(Model::from_xml_str(ARM, None).expect("arm model loads"))
}

fn bits(values: &[f64]) -> Vec<u64> {
    values.iter().map(|v| v.to_bits()).collect()
}

/// Steps `n` times with a time-varying control and returns the final qpos bits.
fn run(model: &Arc<Model>, n: usize) -> Vec<u64> {
    let mut data = Data::new(model).unwrap();
    for i in 0..n {
        let t = i as f64 * 0.01;
        let ctrl: Vec<f64> = (0..model.nu())
            .map(|k| (t + k as f64).sin() * 0.4)
            .collect();
        data.set_ctrl(&ctrl).unwrap();
        data.step().unwrap();
    }
    bits(data.qpos())
}

fn humanoid() -> Arc<Model> {
    Arc::new(Model::from_xml_path("/usr/share/mujoco/model/humanoid/humanoid.xml").unwrap())
}

#[test]
fn same_model_and_state_give_bit_identical_trajectories() {
    let model = humanoid();
    let a = run(&model, 300);
    let b = run(&model, 300);
    assert_eq!(a, b);
    // The control actually matters, so the comparison is not vacuous.
    let mut idle = Data::new(&model).unwrap();
    for _ in 0..300 {
        idle.step().unwrap();
    }
    assert_ne!(bits(idle.qpos()), a);
}

#[test]
fn two_threads_sharing_a_model_match_one_thread() {
    let model = humanoid();
    let reference = run(&model, 200);
    let handles: Vec<_> = (0..2)
        .map(|_| {
            let model = Arc::clone(&model);
            thread::spawn(move || run(&model, 200))
        })
        .collect();
    for h in handles {
        assert_eq!(h.join().unwrap(), reference);
    }
}

#[test]
fn unknown_names_are_typed_errors_listing_what_exists() {
    let model = arm();
    let err = model.joint("elbow").unwrap_err();
    match &err {
        Error::NotFound {
            kind,
            name,
            available,
        } => {
            assert_eq!(*kind, ObjKind::Joint);
            assert_eq!(name, "elbow");
            assert!(
                available.contains("\"j1\"") && available.contains("box_free"),
                "{available}"
            );
        }
        other => panic!("expected NotFound, got {other:?}"),
    }
    let text = err.to_string();
    assert!(
        text.contains("no joint named \"elbow\"") && text.contains("4 joint"),
        "{text}"
    );
    assert!(model
        .site("nope")
        .unwrap_err()
        .to_string()
        .contains("\"tip\""));
    assert!(matches!(
        model.key("nope"),
        Err(Error::NotFound {
            kind: ObjKind::Key,
            ..
        })
    ));
}

#[test]
fn out_of_range_indices_are_typed_errors() {
    let model = arm();
    let err = model.id_at::<JointId>(99).unwrap_err();
    assert_eq!(
        err,
        Error::IndexOutOfRange {
            kind: ObjKind::Joint,
            index: 99,
            count: 4
        }
    );
    assert!(
        err.to_string()
            .contains("joint index 99 is out of range: the model has 4"),
        "{err}"
    );
    assert!(model.id_at::<JointId>(3).is_ok());
    assert!(model.id_at::<SensorId>(2).is_err());
    assert_eq!(model.ids::<BodyId>().count(), model.nbody());
}

#[test]
fn ids_from_another_model_are_rejected() {
    let a = arm();
    let b = arm();
    let j1_of_a = a.joint("j1").unwrap();
    let data_b = Data::new(&b).unwrap();
    let err = data_b.joint_qpos(j1_of_a).unwrap_err();
    match &err {
        Error::ForeignId {
            kind,
            index,
            id_model,
            model,
        } => {
            assert_eq!((*kind, *index), (ObjKind::Joint, j1_of_a.index()));
            assert_eq!((*id_model, *model), (a.uid(), b.uid()));
        }
        other => panic!("expected ForeignId, got {other:?}"),
    }
    assert!(err.to_string().contains("used with model"), "{err}");
    assert!(data_b.site_xpos(a.site("tip").unwrap()).is_err());
    assert!(b.joint_range(j1_of_a).is_err());
    assert!(data_b.jac_site(a.site("tip").unwrap()).is_err());
}

#[test]
fn wrong_length_and_non_finite_writes_are_rejected() {
    let model = arm();
    let mut data = Data::new(&model).unwrap();
    let err = data.set_ctrl(&[0.1]).unwrap_err();
    assert_eq!(
        err,
        Error::LengthMismatch {
            what: "ctrl".into(),
            expected: 2,
            got: 1
        }
    );
    assert!(
        err.to_string().contains("ctrl: expected 2 values, got 1"),
        "{err}"
    );
    let err = data.set_ctrl(&[0.1, f64::NAN]).unwrap_err();
    assert!(matches!(err, Error::NonFinite { index: 1, .. }), "{err:?}");
    assert!(err.to_string().contains("ctrl[1] = NaN"), "{err}");
    assert_eq!(data.ctrl(), &[0.0, 0.0], "a rejected write changes nothing");
    let free = model.joint("box_free").unwrap();
    let err = data.set_joint_qpos(free, &[0.0; 3]).unwrap_err();
    assert!(
        err.to_string().contains("expected 7 values, got 3"),
        "{err}"
    );
    assert!(data.set_qvel(&vec![0.0; model.nv() + 1]).is_err());
    assert!(data.set_xfrc_applied(&[0.0; 5]).is_err());
    data.set_ctrl(&[0.5, -0.5]).unwrap();
    assert_eq!(data.ctrl(), &[0.5, -0.5]);
    data.set_joint_qpos(free, &[1.0, 2.0, 3.0, 1.0, 0.0, 0.0, 0.0])
        .unwrap();
    assert_eq!(
        data.joint_qpos(free).unwrap(),
        &[1.0, 2.0, 3.0, 1.0, 0.0, 0.0, 0.0]
    );
    assert_eq!(&data.qpos()[3..6], &[1.0, 2.0, 3.0]);
}

#[test]
fn jac_site_matches_finite_differences_of_the_site_position() {
    let model = arm();
    let tip = model.site("tip").unwrap();
    let mut data = Data::new(&model).unwrap();
    data.set_qpos(&[0.4, -0.7, 1.1, 0.5, 0.5, 0.2, 1.0, 0.0, 0.0, 0.0])
        .unwrap();
    data.forward().unwrap();
    let jac = data.jac_site(tip).unwrap();
    let nv = model.nv();
    assert_eq!((jac.pos.len(), jac.rot.len()), (3 * nv, 3 * nv));
    let q0 = data.qpos().to_vec();
    let eps = 1e-6;
    // The hinges have qpos index == dof index (0..3).
    for dof in 0..3 {
        let mut plus = q0.clone();
        plus[dof] += eps;
        data.set_qpos(&plus).unwrap();
        data.forward().unwrap();
        let p_plus = data.site_xpos(tip).unwrap();
        let mut minus = q0.clone();
        minus[dof] -= eps;
        data.set_qpos(&minus).unwrap();
        data.forward().unwrap();
        let p_minus = data.site_xpos(tip).unwrap();
        for row in 0..3 {
            let fd = (p_plus[row] - p_minus[row]) / (2.0 * eps);
            let analytic = jac.pos[row * nv + dof];
            assert!(
                (fd - analytic).abs() < 1e-6,
                "row {row} dof {dof}: fd {fd} vs {analytic}"
            );
        }
    }
    // The box's dofs do not move the tip; the hinges do.
    for row in 0..3 {
        assert!(jac.pos[row * nv + 3..row * nv + 9]
            .iter()
            .all(|&v| v == 0.0));
    }
    assert!(jac.pos.iter().any(|v| v.abs() > 0.1));
    // Body Jacobian of the free box: identity in the translational dofs.
    data.set_qpos(&q0).unwrap();
    data.forward().unwrap();
    let jb = data.jac_body(model.body("box").unwrap()).unwrap();
    for row in 0..3 {
        for col in 0..nv {
            let expected = if col == 3 + row { 1.0 } else { 0.0 };
            assert!(
                (jb.pos[row * nv + col] - expected).abs() < 1e-12,
                "row {row} col {col}"
            );
        }
    }
    let mut short = vec![0.0; 3];
    let mut rot = vec![0.0; 3 * nv];
    assert!(matches!(
        data.jac_site_into(tip, &mut short, &mut rot),
        Err(Error::LengthMismatch { .. })
    ));
}

#[test]
fn solve_m_inverts_the_full_mass_matrix() {
    let model = arm();
    let mut data = Data::new(&model).unwrap();
    data.set_qpos(&[0.4, -0.7, 1.1, 0.5, 0.5, 0.2, 1.0, 0.0, 0.0, 0.0])
        .unwrap();
    data.forward().unwrap();
    let nv = model.nv();
    let m = data.mass_matrix().unwrap();
    for r in 0..nv {
        assert!(m[r * nv + r] > 0.0, "diagonal {r}");
        for c in 0..nv {
            assert!(
                (m[r * nv + c] - m[c * nv + r]).abs() < 1e-12,
                "symmetry ({r},{c})"
            );
        }
    }
    // Solve M X = M (nv right-hand sides: the columns, which equal the rows) => X = I.
    let x = data.solve_m(&m).unwrap();
    for r in 0..nv {
        for c in 0..nv {
            let expected = if r == c { 1.0 } else { 0.0 };
            assert!(
                (x[r * nv + c] - expected).abs() < 1e-9,
                "({r},{c}) = {}",
                x[r * nv + c]
            );
        }
    }
    // And M (M^-1 y) = y for an arbitrary y.
    let y: Vec<f64> = (0..nv).map(|i| (i as f64 * 1.7).sin()).collect();
    let sol = data.solve_m(&y).unwrap();
    for r in 0..nv {
        let back: f64 = (0..nv).map(|c| m[r * nv + c] * sol[c]).sum();
        assert!((back - y[r]).abs() < 1e-9);
    }
    assert!(matches!(
        data.solve_m(&y[..nv - 1]),
        Err(Error::LengthMismatch { .. })
    ));
    assert!(
        data.qfrc_bias().iter().any(|v| v.abs() > 1e-3),
        "gravity shows up in qfrc_bias"
    );
}

#[test]
fn snapshot_restore_round_trip_is_bit_exact() {
    let model = arm();
    let mut data = Data::new(&model).unwrap();
    for i in 0..200 {
        data.set_ctrl(&[(i as f64 * 0.05).sin(), 0.3]).unwrap();
        data.step().unwrap();
    }
    let snap: State = data.snapshot().unwrap();
    let continue_from = |data: &mut Data| {
        for i in 0..150 {
            data.set_ctrl(&[(i as f64 * 0.07).cos(), -0.2]).unwrap();
            data.step().unwrap();
        }
        (bits(data.qpos()), bits(data.qvel()), data.time().to_bits())
    };
    let first = continue_from(&mut data);
    data.restore(&snap).unwrap();
    assert_eq!(data.snapshot().unwrap(), snap);
    let second = continue_from(&mut data);
    assert_eq!(first, second);
    // Into a fresh simulation of the same model, too.
    let mut fresh = Data::new(&model).unwrap();
    fresh.restore(&snap).unwrap();
    assert_eq!(continue_from(&mut fresh), first);
    // And the trajectory did move, so the comparison means something.
    assert_ne!(first.0, bits(&snap.qpos));
    // A snapshot of another model is refused.
    let other = arm();
    let mut other_data = Data::new(&other).unwrap();
    assert!(matches!(
        other_data.restore(&snap),
        Err(Error::ForeignState { .. })
    ));
    let mut resized = snap.clone();
    resized.qpos.pop();
    assert!(matches!(
        data.restore(&resized),
        Err(Error::LengthMismatch { .. })
    ));
}

#[test]
fn keyframe_reset_and_invalid_keys() {
    let model = arm();
    let mut data = Data::new(&model).unwrap();
    data.reset_keyframe("bent").unwrap();
    assert_eq!(&data.qpos()[..3], &[0.5, 0.3, -0.2]);
    data.step().unwrap();
    let before = bits(data.qpos());
    let err = data.reset_keyframe("missing").unwrap_err();
    assert!(
        err.to_string().contains("no keyframe named \"missing\""),
        "{err}"
    );
    let err = data.reset_keyframe(3usize).unwrap_err();
    assert_eq!(
        err,
        Error::IndexOutOfRange {
            kind: ObjKind::Key,
            index: 3,
            count: 1
        }
    );
    let other = arm();
    let foreign: KeyId = other.key("bent").unwrap();
    assert!(matches!(
        data.reset_keyframe(foreign),
        Err(Error::ForeignId { .. })
    ));
    assert_eq!(
        bits(data.qpos()),
        before,
        "invalid keys leave the state alone"
    );
    data.reset_keyframe(model.key("bent").unwrap()).unwrap();
    assert_eq!(data.time(), 0.0);
    data.reset().unwrap();
    assert_eq!(&data.qpos()[..3], &[0.0, 0.0, 0.0]);
}

#[test]
fn poses_sensors_contacts_and_rays() {
    let model = arm();
    let mut data = Data::new(&model).unwrap();
    for _ in 0..600 {
        data.step().unwrap();
    }
    data.forward().unwrap();
    // Sensors agree with the state they measure.
    let j1 = model.joint("j1").unwrap();
    assert_eq!(
        data.sensor(model.sensor("j1_pos").unwrap()).unwrap(),
        data.joint_qpos(j1).unwrap()
    );
    let tip = model.site("tip").unwrap();
    let tip_sensor = data.sensor(model.sensor("tip_pos").unwrap()).unwrap();
    assert_eq!(tip_sensor, &data.site_xpos(tip).unwrap()[..]);
    // The box rests on the floor: its center at half its height, contacts carry its weight.
    let boxb = model.body("box").unwrap();
    let pos = data.body_xpos(boxb).unwrap();
    assert!((pos[2] - 0.05).abs() < 2e-3, "box z = {}", pos[2]);
    let quat = data.body_xquat(boxb).unwrap();
    assert!((quat.iter().map(|q| q * q).sum::<f64>() - 1.0).abs() < 1e-9);
    let box_geom = model.geom("box_geom").unwrap();
    let floor = model.geom("floor").unwrap();
    let contacts: Vec<_> = data.contacts().collect();
    assert!(!contacts.is_empty());
    let mut fz = 0.0;
    for c in &contacts {
        assert!([c.geom1, c.geom2].contains(&box_geom) && [c.geom1, c.geom2].contains(&floor));
        let f = data.contact_force(c.index).unwrap();
        assert!(f[0] >= 0.0, "normal force pushes apart: {f:?}");
        let world = data.contact_force_world(c.index).unwrap();
        fz += if c.geom2 == box_geom {
            world[2]
        } else {
            -world[2]
        };
    }
    let weight = model.body_mass(boxb).unwrap() * 9.81;
    assert!(
        (fz - weight).abs() < 0.05 * weight,
        "contact force {fz} vs weight {weight}"
    );
    assert!(matches!(
        data.contact(contacts.len()),
        Err(Error::ContactOutOfRange { .. })
    ));
    // A ray straight down onto the box hits its top face; excluding the box, the floor.
    let origin = [pos[0], pos[1], 1.0];
    let hit = data
        .ray(origin, [0.0, 0.0, -1.0], &RayFilter::default())
        .unwrap()
        .expect("hit");
    assert_eq!(hit.geom, box_geom);
    assert!(
        (hit.distance - (1.0 - pos[2] - 0.05)).abs() < 1e-3,
        "{hit:?}"
    );
    let filter = RayFilter {
        exclude_body: Some(boxb),
        ..RayFilter::default()
    };
    let hit = data
        .ray(origin, [0.0, 0.0, -1.0], &filter)
        .unwrap()
        .expect("floor");
    assert_eq!(hit.geom, floor);
    assert!((hit.distance - 1.0).abs() < 1e-9);
    assert_eq!(
        data.ray(origin, [0.0, 0.0, 1.0], &RayFilter::default())
            .unwrap(),
        None
    );
    assert!(data.ray(origin, [0.0; 3], &RayFilter::default()).is_err());
    assert!(data
        .ray(
            [f64::NAN, 0.0, 0.0],
            [0.0, 0.0, -1.0],
            &RayFilter::default()
        )
        .is_err());
}

#[test]
fn step1_step2_equals_step_and_clone_is_deep() {
    let model = arm();
    let mut a = Data::new(&model).unwrap();
    let mut b = Data::new(&model).unwrap();
    for i in 0..100 {
        let ctrl = [(i as f64 * 0.1).sin(), 0.2];
        a.set_ctrl(&ctrl).unwrap();
        a.step().unwrap();
        b.step1().unwrap();
        b.set_ctrl(&ctrl).unwrap();
        b.step2().unwrap();
    }
    assert_eq!(bits(a.qpos()), bits(b.qpos()));
    let mut c = a.try_clone().unwrap();
    assert_eq!(bits(c.qpos()), bits(a.qpos()));
    c.step().unwrap();
    assert_ne!(c.time(), a.time(), "the clone steps on its own");
}
