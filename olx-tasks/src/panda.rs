//! What the Panda scenes share: the robot include and its splicing into a scene document, and
//! the mapping of controller errors to env errors.

use olx_core::control::ControlError;
use olx_core::env::EnvError;
use olx_core::mj;

/// The Panda robot include (`models/panda_robot.xml`), embedded at build time.
pub const ROBOT_XML: &str = include_str!("../../models/panda_robot.xml");

/// The include element a scene's MJCF uses for the robot, which [`splice_robot`] replaces.
pub const ROBOT_INCLUDE: &str = r#"<include file="panda_robot.xml"/>"#;

/// `scene` (the MJCF of `file`, which includes the robot) as one self-contained document: its
/// robot `<include>` replaced by the children of [`ROBOT_XML`]'s `<mujocoinclude>` (what
/// MuJoCo's include does), so the model loads from memory without the `models/` directory.
/// Errors with [`mj::Error::InvalidArgument`], naming `file`, if either document lacks the
/// expected element.
///
/// ```
/// let xml = olx_tasks::panda::splice_robot("<mujoco><include file=\"panda_robot.xml\"/></mujoco>", "s.xml")?;
/// assert!(xml.contains("link7") && !xml.contains("<include"));
/// assert!(olx_tasks::panda::splice_robot("<mujoco/>", "s.xml").is_err());
/// # Ok::<(), olx_core::mj::Error>(())
/// ```
pub fn splice_robot(scene: &str, file: &str) -> Result<String, mj::Error> {
    let bad = |what: String| mj::Error::InvalidArgument(format!("{file}: {what}"));
    let open = "<mujocoinclude>";
    // The last opening tag is the element (the file's header comment also names it).
    let start = ROBOT_XML
        .rfind(open)
        .ok_or_else(|| bad("panda_robot.xml has no <mujocoinclude>".into()))?
        + open.len();
    let end = ROBOT_XML
        .rfind("</mujocoinclude>")
        .ok_or_else(|| bad("panda_robot.xml has no </mujocoinclude>".into()))?;
    if !scene.contains(ROBOT_INCLUDE) {
        return Err(bad("does not include panda_robot.xml".into()));
    }
    Ok(scene.replacen(ROBOT_INCLUDE, &ROBOT_XML[start..end], 1))
}

/// A controller error as an env error: MuJoCo's as [`EnvError::Physics`], the others (bad
/// gains or limits) as [`EnvError::InvalidSpec`] named `what`.
pub fn control_error(what: &'static str) -> impl Fn(ControlError) -> EnvError + Copy {
    move |e| match e {
        ControlError::Mujoco(e) => EnvError::Physics(e),
        other => EnvError::InvalidSpec {
            name: what.into(),
            reason: other.to_string(),
        },
    }
}
