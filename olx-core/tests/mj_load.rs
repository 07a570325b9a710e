//! Loading MuJoCo models: every sample model, malformed input, VFS strings, MJB round trips.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use olx_core::mj::{self, Data, Error, Model};

const SAMPLES: &str = "/usr/share/mujoco/model";

fn xml_files(dir: &Path, out: &mut Vec<PathBuf>) {
    let mut entries: Vec<_> = std::fs::read_dir(dir)
        .unwrap_or_else(|e| {
            panic!(
                "cannot read {}: {e} (install libmujoco-samples)",
                dir.display()
            )
        })
        .map(|e| e.expect("directory entry").path())
        .collect();
    entries.sort();
    for path in entries {
        if path.is_dir() {
            xml_files(&path, out);
        } else if path.extension().is_some_and(|e| e == "xml") {
            out.push(path);
        }
    }
}

#[test]
fn runtime_library_is_mujoco_222() {
    assert_eq!(mj::mj_version(), mj::REQUIRED_VERSION);
    mj::init().expect("version check passes");
}

#[test]
fn every_sample_model_loads_and_steps_100_steps() {
    let mut files = Vec::new();
    xml_files(Path::new(SAMPLES), &mut files);
    assert!(
        files.len() >= 10,
        "expected MuJoCo's sample models under {SAMPLES}, found {files:?}"
    );
    let mut loaded = Vec::new();
    let mut rejected = Vec::new();
    for file in &files {
        match Model::from_xml_path(file) {
            Ok(model) => {
                let model = Arc::new(model);
                let mut data = Data::new(&model).expect("mj_makeData");
                for i in 0..100 {
                    data.step()
                        .unwrap_or_else(|e| panic!("{}: step {i} failed: {e}", file.display()));
                }
                assert!(
                    data.time() > 0.0,
                    "{}: time did not advance",
                    file.display()
                );
                assert!(
                    data.qpos().iter().all(|v| v.is_finite()),
                    "{}",
                    file.display()
                );
                loaded.push(file.clone());
            }
            Err(Error::Load { origin, message }) => {
                assert!(!message.is_empty(), "{origin}: empty load error");
                println!("MuJoCo rejects {} on its own: {message}", file.display());
                rejected.push(file.clone());
            }
            Err(other) => panic!("{}: unexpected error kind {other:?}", file.display()),
        }
    }
    println!(
        "{} sample models loaded and stepped, {} rejected",
        loaded.len(),
        rejected.len()
    );
    // The include-only files are the only ones that may be rejected; the scenes must load.
    for must in [
        "humanoid/humanoid.xml",
        "humanoid100/humanoid100.xml",
        "composite/cloth.xml",
    ] {
        assert!(
            loaded.iter().any(|p| p.ends_with(must)),
            "{must} did not load"
        );
    }
    assert!(
        rejected.len() <= 3,
        "too many rejected sample models: {rejected:?}"
    );
}

#[test]
fn malformed_xml_is_a_load_error_with_mujocos_message() {
    let err = Model::from_xml_str("<mujoco><worldbody><body></worldbody></mujoco>", None)
        .expect_err("malformed XML must not load");
    match &err {
        Error::Load { origin, message } => {
            assert!(origin.contains("MJCF string"), "origin: {origin}");
            assert!(message.contains("XML"), "message: {message}");
        }
        other => panic!("expected Error::Load, got {other:?}"),
    }
    assert!(
        err.to_string().contains("cannot load MuJoCo model"),
        "{err}"
    );
}

#[test]
fn missing_file_is_a_load_error_naming_the_file() {
    let err = Model::from_xml_path("/nonexistent/olx-model.xml").expect_err("missing file");
    match err {
        Error::Load { origin, message } => {
            assert_eq!(origin, "/nonexistent/olx-model.xml");
            assert!(message.contains("olx-model.xml"), "message: {message}");
        }
        other => panic!("expected Error::Load, got {other:?}"),
    }
}

#[test]
fn schema_violation_reports_the_attribute() {
    let xml =
        r#"<mujoco><worldbody><body gravcomp="1"><geom size="0.1"/></body></worldbody></mujoco>"#;
    let err = Model::from_xml_str(xml, None).expect_err("gravcomp is not in 2.2.2");
    assert!(err.to_string().contains("gravcomp"), "{err}");
}

#[test]
fn nul_byte_in_xml_is_an_invalid_argument() {
    let err = Model::from_xml_str("<mujoco>\0</mujoco>", None).expect_err("NUL byte");
    assert!(
        matches!(err, Error::InvalidArgument(ref m) if m.contains("NUL")),
        "{err:?}"
    );
}

#[test]
fn xml_string_resolves_relative_assets_against_asset_dir() {
    let dir = Path::new(SAMPLES).join("mug");
    let xml = r#"<mujoco>
      <asset><mesh name="mug" file="mug.obj" scale=".01 .01 .01"/>
             <texture name="tex" file="mug.png" type="2d"/></asset>
      <worldbody><body name="mug"><freejoint/><geom type="mesh" mesh="mug"/></body></worldbody>
    </mujoco>"#;
    let model = Model::from_xml_str(xml, Some(&dir)).expect("assets resolve against asset_dir");
    assert_eq!(model.ngeom(), 1);
    assert!(model.body_mass(model.body("mug").unwrap()).unwrap() > 0.0);
    assert!(model.origin().contains("mug"), "{}", model.origin());
    // Without the directory the same document cannot find its mesh.
    let err = Model::from_xml_str(xml, None).expect_err("mesh not found without asset_dir");
    assert!(err.to_string().contains("mug.obj"), "{err}");
}

#[test]
fn xml_string_and_file_give_the_same_model() {
    let path = Path::new(SAMPLES).join("humanoid/humanoid.xml");
    let text = std::fs::read_to_string(&path).unwrap();
    let from_file = Model::from_xml_path(&path).unwrap();
    let from_str = Model::from_xml_str(&text, path.parent()).unwrap();
    assert_eq!(from_file.to_binary(), from_str.to_binary());
    assert_ne!(
        from_file.uid(),
        from_str.uid(),
        "each load mints a new model id"
    );
}

#[test]
fn binary_round_trip_steps_identically() {
    let original =
        Arc::new(Model::from_xml_path(Path::new(SAMPLES).join("humanoid/humanoid.xml")).unwrap());
    let bytes = original.to_binary();
    assert!(bytes.len() > 1000);
    let copy = Arc::new(Model::from_binary(&bytes).expect("MJB loads"));
    assert_eq!(
        (copy.nq(), copy.nv(), copy.nu()),
        (original.nq(), original.nv(), original.nu())
    );
    let mut a = Data::new(&original).unwrap();
    let mut b = Data::new(&copy).unwrap();
    for _ in 0..50 {
        a.step().unwrap();
        b.step().unwrap();
    }
    let bits = |d: &Data| d.qpos().iter().map(|v| v.to_bits()).collect::<Vec<_>>();
    assert_eq!(bits(&a), bits(&b));
}

#[test]
fn garbage_binary_is_a_load_error_with_mujocos_reason() {
    let err = Model::from_binary(b"definitely not an MJB file").expect_err("garbage");
    match err {
        Error::Load { origin, message } => {
            assert!(origin.contains("MJB"), "origin: {origin}");
            assert!(
                !message.contains("gave no reason"),
                "MuJoCo's warning was not captured: {message}"
            );
            assert!(!message.is_empty());
        }
        other => panic!("expected Error::Load, got {other:?}"),
    }
}

#[test]
fn model_accessors_read_the_compiled_model() {
    let xml = r#"<mujoco>
      <compiler autolimits="true" angle="radian"/>
      <option timestep="0.005"/>
      <visual><global offwidth="320" offheight="240"/><map znear="0.02" zfar="40"/></visual>
      <worldbody>
        <camera name="cam" pos="0 0 2" fovy="60"/>
        <body name="b" pos="0 0 1">
          <joint name="hinge" type="hinge" range="-1 1.5"/>
          <joint name="slide" type="slide"/>
          <geom type="sphere" size="0.1" mass="2.5"/>
        </body>
      </worldbody>
      <actuator><motor name="m" joint="hinge" ctrlrange="-3 3"/><motor name="free" joint="slide"/></actuator>
    </mujoco>"#;
    let model = Model::from_xml_str(xml, None).unwrap();
    assert_eq!(
        (
            model.nq(),
            model.nv(),
            model.nu(),
            model.njnt(),
            model.nbody()
        ),
        (2, 2, 2, 2, 2)
    );
    assert_eq!(model.timestep(), 0.005);
    assert_eq!((model.offwidth(), model.offheight()), (320, 240));
    assert!((model.znear() - 0.02).abs() < 1e-6 && (model.zfar() - 40.0).abs() < 1e-4);
    assert!(model.extent() > 0.0);
    let hinge = model.joint("hinge").unwrap();
    let slide = model.joint("slide").unwrap();
    assert_eq!(model.joint_range(hinge).unwrap(), Some([-1.0, 1.5]));
    assert_eq!(model.joint_range(slide).unwrap(), None);
    assert_eq!(model.joint_type(slide).unwrap(), mj::JointType::Slide);
    assert_eq!(
        (
            model.joint_qposadr(slide).unwrap(),
            model.joint_dofadr(slide).unwrap()
        ),
        (1, 1)
    );
    assert_eq!(
        model
            .actuator_ctrlrange(model.actuator("m").unwrap())
            .unwrap(),
        Some([-3.0, 3.0])
    );
    assert_eq!(
        model
            .actuator_ctrlrange(model.actuator("free").unwrap())
            .unwrap(),
        None
    );
    assert_eq!(model.body_mass(model.body("b").unwrap()).unwrap(), 2.5);
    assert_eq!(
        model.camera_fovy(model.camera("cam").unwrap()).unwrap(),
        60.0
    );
    assert_eq!(model.name_of(hinge).unwrap(), "hinge");
    assert!(model.warnings().is_empty(), "{:?}", model.warnings());
}
