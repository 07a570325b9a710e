//! The MJCF of SinglePillDispense: the two ARX-5 arms of [`super::MODEL_XML`] with a pill
//! bottle in the right hand, its cap (upside up, as a cup) in the left, and the pills.
//!
//! Sizes from the paper: the bottle is 1.7 in (43.2 mm) in diameter and 2.8 in (71.1 mm)
//! long, each pill weighs about 0.6 g. The bottle and the cap are rigid parts of the hands
//! that hold them (their geoms are children of `link6`, the grasp centred on the tool centre
//! point, the bottle's axis along the tool's z), so a grasp never slips; the pills are free
//! bodies (capsules). The bottle's wall is a ring of boxes, its bottom a disc, its mouth the
//! full inner diameter; the cap is a shallow cup of the same construction. Friction cones are
//! pyramidal with impratio 1 (the robot model's elliptic cones cost about 3.5x more here).

/// Geometry of the bottle, cap and pills (m, kg).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PillSceneConfig {
    /// Number of pills (the paper: up to 24).
    pub pills: usize,
    /// Pill capsule radius (default 3.5 mm).
    pub pill_radius: f64,
    /// Pill capsule half-length of the cylinder part (default 3 mm).
    pub pill_half_length: f64,
    /// Pill mass (default 0.6 g).
    pub pill_mass: f64,
    /// Bottle outer radius (default 21.6 mm) and length (default 71.1 mm).
    pub bottle_radius: f64,
    /// Bottle length.
    pub bottle_length: f64,
    /// Cap outer radius (default 24 mm) and depth (default 16 mm).
    pub cap_radius: f64,
    /// Cap depth.
    pub cap_depth: f64,
    /// Wall thickness of bottle and cap (default 2 mm).
    pub wall: f64,
}

impl Default for PillSceneConfig {
    fn default() -> Self {
        Self {
            pills: 24,
            pill_radius: 0.0035,
            pill_half_length: 0.003,
            pill_mass: 0.0006,
            bottle_radius: 0.0216,
            bottle_length: 0.0711,
            cap_radius: 0.024,
            cap_depth: 0.016,
            wall: 0.002,
        }
    }
}

/// Distance of the held objects' axes from `link6` along its x (the tool centre point).
pub const GRASP_X: f64 = 0.137;

/// Wall segments of the bottle and the cap.
const SEGMENTS: usize = 16;

/// A cup of `radius` and `height` (wall `wall`, open at +z) centred at `(x, 0, z0)` of the
/// body frame, as geoms named `<name>_wall<k>` and `<name>_bottom`.
fn cup(name: &str, x: f64, z0: f64, radius: f64, height: f64, wall: f64, rgba: &str) -> String {
    let mut s = String::new();
    let r = radius - wall / 2.0;
    let half_chord = r * (std::f64::consts::PI / SEGMENTS as f64).tan() + wall / 2.0;
    for k in 0..SEGMENTS {
        let th = 2.0 * std::f64::consts::PI * k as f64 / SEGMENTS as f64;
        s.push_str(&format!(
            "<geom name=\"{name}_wall{k}\" class=\"held\" type=\"box\" size=\"{:.5} {:.5} {:.5}\" \
             pos=\"{:.5} {:.5} {:.5}\" euler=\"0 0 {th:.5}\" rgba=\"{rgba}\"/>\n",
            wall / 2.0,
            half_chord,
            height / 2.0,
            x + r * th.cos(),
            r * th.sin(),
            z0,
        ));
    }
    s.push_str(&format!(
        "<geom name=\"{name}_bottom\" class=\"held\" type=\"cylinder\" size=\"{radius:.5} {:.5}\" \
         pos=\"{x:.5} 0 {:.5}\" rgba=\"{rgba}\"/>\n",
        wall / 2.0,
        z0 - height / 2.0 + wall / 2.0,
    ));
    s
}

/// The scene's MJCF. Errors (a message) when [`super::MODEL_XML`] lacks the anchors the
/// scene attaches to.
pub fn scene_xml(cfg: &PillSceneConfig) -> Result<String, String> {
    let mut xml = super::MODEL_XML.to_string();
    let replace = |xml: &mut String, anchor: &str, with: String| -> Result<(), String> {
        let at = xml
            .find(anchor)
            .ok_or_else(|| format!("arx5_bimanual.xml has no `{anchor}`"))?;
        xml.insert_str(at + anchor.len(), &with);
        Ok(())
    };
    let defaults = "\n    <default class=\"held\">\n      <geom density=\"0\" contype=\"0\" \
                    conaffinity=\"1\" friction=\"0.6 0.005 0.0001\" solref=\"0.004 1\"/>\n    \
                    </default>\n    <default class=\"pill\">\n      <geom type=\"capsule\" \
                    contype=\"1\" conaffinity=\"1\" friction=\"0.5 0.005 0.0001\" \
                    solref=\"0.004 1\" condim=\"3\" rgba=\"0.95 0.95 0.9 1\"/>\n    \
                    </default>";
    replace(&mut xml, "<default>", defaults.to_string())?;
    // Pyramidal friction cones and impratio 1: the Menagerie's elliptic cones with impratio 10
    // keep grasps from slipping, but here the held objects are part of the hands, and with the
    // pills settled in the bottle the pyramidal cones step about 3.5x faster
    // (`cargo run --release --example bench_bimanual`).
    let option = "cone=\"elliptic\" impratio=\"10\"";
    if !xml.contains(option) {
        return Err(format!("arx5_bimanual.xml has no `{option}`"));
    }
    xml = xml.replacen(option, "cone=\"pyramidal\" impratio=\"1\"", 1);
    let bottle = cup(
        "bottle",
        GRASP_X,
        0.0,
        cfg.bottle_radius,
        cfg.bottle_length,
        cfg.wall,
        "0.85 0.45 0.1 0.6",
    );
    replace(
        &mut xml,
        "<site name=\"right_tcp\" pos=\"0.137 0 0\" size=\"0.006\" rgba=\"0 1 0 1\" group=\"3\"/>\n",
        bottle,
    )?;
    let cap = cup(
        "cap",
        GRASP_X,
        0.0,
        cfg.cap_radius,
        cfg.cap_depth,
        cfg.wall,
        "0.9 0.9 0.95 1",
    );
    replace(
        &mut xml,
        "<site name=\"left_tcp\" pos=\"0.137 0 0\" size=\"0.006\" rgba=\"0 1 0 1\" group=\"3\"/>\n",
        cap,
    )?;
    let mut pills = String::new();
    for i in 0..cfg.pills {
        pills.push_str(&format!(
            "    <body name=\"pill{i}\" pos=\"0 0 {:.3}\">\n      <freejoint name=\"pill{i}\"/>\n      \
             <geom class=\"pill\" size=\"{} {}\" mass=\"{}\"/>\n    </body>\n",
            -0.5 - 0.02 * i as f64,
            cfg.pill_radius,
            cfg.pill_half_length,
            cfg.pill_mass
        ));
    }
    let end = xml
        .rfind("</worldbody>")
        .ok_or("arx5_bimanual.xml has no </worldbody>")?;
    xml.insert_str(end, &pills);
    // The home keyframe covers the arms only; the pills' free joints make it too short.
    let key_start = xml.find("<keyframe>").ok_or("no <keyframe>")?;
    let key_end = xml.find("</keyframe>").ok_or("no </keyframe>")? + "</keyframe>".len();
    xml.replace_range(key_start..key_end, "");
    Ok(xml)
}
