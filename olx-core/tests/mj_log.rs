//! MuJoCo must never write MUJOCO_LOG.TXT (its default for warnings and errors) into the
//! current directory. This binary holds a single test because it changes the working directory.

use std::sync::Arc;

use olx_core::mj::{Data, Model};

#[test]
fn warnings_and_errors_leave_no_mujoco_log_in_the_working_directory() {
    let dir = tempfile::tempdir().expect("temp dir");
    std::env::set_current_dir(dir.path()).expect("chdir");

    // A loader warning (bad MJB) and a failed load.
    assert!(Model::from_binary(&[1, 2, 3, 4, 5, 6, 7, 8]).is_err());
    assert!(Model::from_xml_str("<mujoco><bad/></mujoco>", None).is_err());

    // A physics warning (NaN velocity) and an error (stack overflow).
    let xml =
        r#"<mujoco><worldbody><body><freejoint/><geom size="0.1"/></body></worldbody></mujoco>"#;
    let model = Arc::new(Model::from_xml_str(xml, None).unwrap());
    let mut data = Data::new(&model).unwrap();
    data.qvel_mut()[0] = f64::NAN;
    assert!(data.step().is_err());
    assert!(
        !data.warnings().is_empty(),
        "the warning text was collected"
    );

    let tiny = r#"<mujoco><size nstack="1000"/><worldbody><geom type="plane" size="5 5 0.1"/>
      <body pos="0 0 1"><freejoint/><geom type="box" size="0.1 0.1 0.1"/></body>
      <body pos="2 0 1"><freejoint/><geom type="box" size="0.1 0.1 0.1"/></body>
      <body pos="4 0 1"><freejoint/><geom type="box" size="0.1 0.1 0.1"/></body>
      <body pos="6 0 1"><freejoint/><geom type="box" size="0.1 0.1 0.1"/></body></worldbody>
      <keyframe><key qpos="0 0 0.09 1 0 0 0 0.01 0 0.24 1 0 0 0 0.02 0 0.39 1 0 0 0 0.03 0 0.54 1 0 0 0"/></keyframe>
      </mujoco>"#;
    let tiny = Arc::new(Model::from_xml_str(tiny, None).unwrap());
    let mut data = Data::new(&tiny).unwrap();
    data.reset_keyframe(0usize).unwrap();
    assert!(matches!(data.step(), Err(olx_core::mj::Error::Mujoco(_))));

    let entries: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert!(
        !entries.iter().any(|name| name == "MUJOCO_LOG.TXT"),
        "MuJoCo wrote a log file: {entries:?}"
    );
}
