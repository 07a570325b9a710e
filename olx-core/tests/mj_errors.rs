//! MuJoCo errors and physics warnings: recovered, typed, never silent, never fatal.

use std::sync::Arc;

use olx_core::mj::{Data, Error, Model, StepError, Warning};

/// Four boxes apart at qpos0 (compiles and steps in a 1000-mjtNum stack); the "pile" keyframe
/// stacks them into each other, and the contact solve overflows the stack
/// (`mju_error("Stack overflow")`).
const TINY_STACK: &str = r#"
<mujoco>
  <size nstack="1000"/>
  <worldbody>
    <geom type="plane" size="5 5 0.1"/>
    <body pos="0 0 1"><freejoint/><geom type="box" size="0.1 0.1 0.1"/></body>
    <body pos="2 0 1"><freejoint/><geom type="box" size="0.1 0.1 0.1"/></body>
    <body pos="4 0 1"><freejoint/><geom type="box" size="0.1 0.1 0.1"/></body>
    <body pos="6 0 1"><freejoint/><geom type="box" size="0.1 0.1 0.1"/></body>
  </worldbody>
  <keyframe>
    <key name="pile" qpos="0 0 0.09 1 0 0 0 0.01 0 0.24 1 0 0 0 0.02 0 0.39 1 0 0 0 0.03 0 0.54 1 0 0 0"/>
  </keyframe>
</mujoco>"#;

/// A pendulum and a resting box, with a contact buffer of one.
const PENDULUM: &str = r#"
<mujoco>
  <size nconmax="1"/>
  <worldbody>
    <geom type="plane" size="1 1 0.1"/>
    <body pos="0 0 1"><joint name="hinge" type="hinge" axis="0 1 0"/>
      <geom type="capsule" fromto="0 0 0 0.3 0 0" size="0.02"/></body>
    <body pos="0.5 0.5 0.049"><freejoint/><geom type="box" size="0.05 0.05 0.05"/></body>
  </worldbody>
  <actuator><motor joint="hinge"/></actuator>
</mujoco>"#;

fn load(xml: &str) -> Arc<Model> {
    Arc::new(Model::from_xml_str(xml, None).expect("model loads"))
}

fn assert_stack_overflow_recovered(model: &Arc<Model>) {
    let mut data = Data::new(model).expect("mj_makeData works with a small stack");
    data.step().expect("the boxes apart fit in the stack");
    data.reset_keyframe("pile").unwrap();
    let err = data.step().expect_err("the pile overflows the stack");
    match &err {
        Error::Mujoco(msg) => assert!(msg.contains("Stack overflow"), "message: {msg}"),
        other => panic!("expected Error::Mujoco, got {other:?}"),
    }
    assert!(data.needs_reset());
    let again = data.step().expect_err("poisoned");
    assert!(
        matches!(&again, Error::NeedsReset { cause } if cause.contains("Stack overflow")),
        "{again:?}"
    );
    assert!(data.forward().is_err() && data.set_ctrl(&[]).is_err() && data.snapshot().is_err());
    data.reset().expect("reset clears the poison");
    assert!(!data.needs_reset());
    for _ in 0..10 {
        data.step().expect("the reset state steps again");
    }
}

#[test]
fn stack_overflow_is_an_error_and_the_process_goes_on() {
    let tiny = load(TINY_STACK);
    assert_stack_overflow_recovered(&tiny);
    // The same thread keeps simulating other models normally.
    let model = load(PENDULUM.replace("<size nconmax=\"1\"/>", "").as_str());
    let mut data = Data::new(&model).unwrap();
    for _ in 0..200 {
        data.step()
            .expect("a healthy model steps after a recovered error");
    }
    assert!(data.time() > 0.39);
}

#[test]
fn stack_overflow_is_recovered_on_other_threads_too() {
    let tiny = load(TINY_STACK);
    let handles: Vec<_> = (0..2)
        .map(|_| {
            let tiny = Arc::clone(&tiny);
            std::thread::spawn(move || assert_stack_overflow_recovered(&tiny))
        })
        .collect();
    for h in handles {
        h.join().expect("thread survived");
    }
}

#[test]
fn nan_velocity_is_reported_as_unstable_not_silently_reset() {
    let model = load(&PENDULUM.replace("<size nconmax=\"1\"/>", ""));
    let mut data = Data::new(&model).unwrap();
    for _ in 0..50 {
        data.step().unwrap();
    }
    let t = data.time();
    data.qvel_mut()[0] = f64::NAN;
    let err = data.step().expect_err("NaN qvel");
    match &err {
        Error::Step(StepError::Unstable {
            warning,
            info,
            time,
            message,
        }) => {
            assert_eq!(*warning, Warning::BadQvel);
            assert_eq!(*info, 0, "dof of the NaN");
            assert_eq!(*time, t);
            assert!(message.contains("QVEL"), "{message}");
        }
        other => panic!("expected Unstable, got {other:?}"),
    }
    assert!(err.to_string().contains("reset"), "{err}");
    assert!(data.time() < t, "MuJoCo did reset the simulation");
    assert!(data.qvel().iter().all(|v| v.is_finite()));
    assert!(!data.needs_reset(), "the reset state is valid");
    data.step().expect("stepping goes on from the reset state");
    assert!(
        data.warnings().iter().any(|w| w.contains("QVEL")),
        "{:?}",
        data.warnings()
    );
}

#[test]
fn huge_force_is_reported_as_unstable_acceleration() {
    let model = load(&PENDULUM.replace("<size nconmax=\"1\"/>", ""));
    let mut data = Data::new(&model).unwrap();
    data.set_qfrc_applied(&[1e300, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
        .unwrap();
    let err = data.step().expect_err("huge acceleration");
    assert!(
        matches!(
            err,
            Error::Step(StepError::Unstable {
                warning: Warning::BadQacc,
                ..
            })
        ),
        "{err:?}"
    );
}

#[test]
fn contact_buffer_overflow_is_reported() {
    let model = load(PENDULUM);
    let mut data = Data::new(&model).unwrap();
    let mut overflow = None;
    for _ in 0..20 {
        if let Err(e) = data.step() {
            overflow = Some(e);
            break;
        }
    }
    match overflow.expect("the resting box makes more than one contact") {
        Error::Step(StepError::Overflow {
            warning, nconmax, ..
        }) => {
            assert_eq!(warning, Warning::ContactFull);
            assert_eq!(nconmax, 1);
        }
        other => panic!("expected Overflow, got {other:?}"),
    }
    // Still overflowing on the next step: reported again, and time goes on (not poisoned).
    let t = data.time();
    assert!(matches!(
        data.step(),
        Err(Error::Step(StepError::Overflow { .. }))
    ));
    assert!(data.time() > t && !data.needs_reset());
}

#[test]
fn nan_control_written_directly_is_reported() {
    let model = load(&PENDULUM.replace("<size nconmax=\"1\"/>", ""));
    let mut data = Data::new(&model).unwrap();
    data.ctrl_mut()[0] = f64::NAN;
    let err = data.step().expect_err("bad control");
    assert!(
        matches!(err, Error::Step(StepError::BadControl { info: 0, .. })),
        "{err:?}"
    );
}
