//! The MJCF of SlipIntoBaggie: the two ARX-5 arms of [`super::MODEL_XML`], the right hand
//! holding a paper slip by the middle of its top edge, the left holding a baggie upright by
//! the middle of its bottom edge, mouth up.
//!
//! Sizes from the paper: the slip is 83.7 × 73.8 mm, the baggie 127 × 76.2 mm.
//!
//! - **The slip** is a 2.2.2 `composite type="cloth"`: a grid of `rows` × `cols` small
//!   spheres (the grid's outline, spheres included, is 73.8 mm wide and about 84 mm long)
//!   whose tree of hinge joints carries the paper's bending stiffness, with shear tendons for
//!   the rest. The element at the middle of the top edge (`slipB0_<cols/2>`) is the grasp:
//!   a rigid part of the right hand's `link6`, so the grasp never slips. The flat sheet lies in
//!   the tool's x–z plane (across the jaws) and hangs along the tool's −z.
//! - **The baggie** is a rigid sleeve (boxes) in the left hand's `link6`: two faces `gap`
//!   apart, two side seams `width` apart, a bottom, and a mouth whose four edges flare outward
//!   (an opened baggie's mouth). Site `bag` marks the middle of its bottom, axes the tool's.
//!
//! Only the slip and the baggie collide with each other (contype/conaffinity 2); neither
//! touches the robot or the table. Camera `side` (not one of the robot's) faces the baggie
//! from the right arm's side, for videos.

/// Geometry and stiffness of the slip and the baggie (m, kg, N·m/rad).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct BaggieSceneConfig {
    /// Grid rows of the slip, along its length (default 8).
    pub rows: usize,
    /// Grid columns, across its width (default 7; odd, so the grasp is in the middle).
    pub cols: usize,
    /// Slip width, spheres included (default 73.8 mm).
    pub slip_width: f64,
    /// Radius of the slip's spheres (default 1 mm).
    pub sphere_radius: f64,
    /// Mass of the slip (default 5 g; paper of 80 g/m² weighs 0.5 g, the extra mass keeps
    /// the explicit integration of its hinges stable at 2 ms).
    pub slip_mass: f64,
    /// Bending stiffness of each hinge of the slip (default 2e-3 N·m/rad).
    pub bend_stiffness: f64,
    /// Damping of each hinge (default 2e-5 N·m·s/rad).
    pub bend_damping: f64,
    /// Armature of each hinge (default 1e-6 kg·m²; it bounds the hinges' frequency).
    pub bend_armature: f64,
    /// Inner width of the baggie (default 76.2 mm).
    pub bag_width: f64,
    /// Inner depth of the baggie, bottom to mouth (default 127 mm).
    pub bag_depth: f64,
    /// Opening between the baggie's faces (default 12 mm).
    pub bag_gap: f64,
    /// Wall thickness of the baggie (default 1.5 mm).
    pub wall: f64,
    /// Length of the flared lips of the mouth (default 12 mm).
    pub flare_length: f64,
    /// Outward tilt of the flared lips (rad; default 0.6).
    pub flare_angle: f64,
}

impl Default for BaggieSceneConfig {
    fn default() -> Self {
        Self {
            rows: 8,
            cols: 7,
            slip_width: 0.0738,
            sphere_radius: 0.001,
            slip_mass: 0.005,
            bend_stiffness: 0.01,
            bend_damping: 1e-4,
            bend_armature: 1e-6,
            bag_width: 0.0762,
            bag_depth: 0.127,
            bag_gap: 0.012,
            wall: 0.0015,
            flare_length: 0.012,
            flare_angle: 0.6,
        }
    }
}

impl BaggieSceneConfig {
    /// Distance between neighbouring grid points of the slip.
    pub fn spacing(&self) -> f64 {
        (self.slip_width - 2.0 * self.sphere_radius) / (self.cols as f64 - 1.0)
    }

    /// The slip's length, spheres included.
    pub fn slip_length(&self) -> f64 {
        self.spacing() * (self.rows as f64 - 1.0) + 2.0 * self.sphere_radius
    }

    /// Column of the grasped element (the middle of the top edge).
    pub fn grasp_col(&self) -> usize {
        self.cols / 2
    }

    /// Errors (a message) for a grid that cannot hold a slip or a slip that cannot fit.
    pub fn validate(&self) -> Result<(), String> {
        if self.rows < 3 || self.cols < 3 || self.cols % 2 == 0 {
            return Err(format!(
                "the slip needs at least 3 rows and an odd number of columns (≥ 3), got {} x {}",
                self.rows, self.cols
            ));
        }
        let positive = [
            self.slip_width,
            self.sphere_radius,
            self.slip_mass,
            self.bend_stiffness,
            self.bag_width,
            self.bag_depth,
            self.bag_gap,
            self.wall,
        ];
        if positive.iter().any(|v| !(*v > 0.0 && v.is_finite())) {
            return Err("sizes, masses and the bending stiffness must be positive".into());
        }
        if self.slip_width >= self.bag_width || self.slip_length() >= self.bag_depth {
            return Err(format!(
                "a {:.1} x {:.1} mm slip cannot fit a {:.1} x {:.1} mm baggie",
                self.slip_width * 1e3,
                self.slip_length() * 1e3,
                self.bag_width * 1e3,
                self.bag_depth * 1e3
            ));
        }
        Ok(())
    }
}

/// Distance of the grasp from `link6` along its x (the tool centre point).
const TCP_X: f64 = 0.137;

/// Height of the baggie's bottom above the left tool centre point (m).
pub const BAG_BOTTOM_Z: f64 = 0.004;

/// The baggie's geoms, in the left `link6` frame (tool centre point at x = [`TCP_X`]).
fn bag(c: &BaggieSceneConfig) -> String {
    let (w, g, d, t) = (c.bag_width, c.bag_gap, c.bag_depth, c.wall);
    let z0 = BAG_BOTTOM_Z;
    let zc = z0 + d / 2.0;
    let mut s = String::new();
    let mut geom = |name: &str, size: [f64; 3], pos: [f64; 3], euler: [f64; 3]| {
        s.push_str(&format!(
            "<geom name=\"bag_{name}\" class=\"bag\" type=\"box\" size=\"{:.5} {:.5} {:.5}\" \
             pos=\"{:.5} {:.5} {:.5}\" euler=\"{:.4} {:.4} {:.4}\"/>\n",
            size[0],
            size[1],
            size[2],
            TCP_X + pos[0],
            pos[1],
            pos[2],
            euler[0],
            euler[1],
            euler[2]
        ));
    };
    let face_y = g / 2.0 + t / 2.0;
    let side_x = w / 2.0 + t / 2.0;
    for (name, sign) in [("front", -1.0), ("back", 1.0)] {
        geom(
            name,
            [w / 2.0 + t, t / 2.0, d / 2.0],
            [0.0, sign * face_y, zc],
            [0.0; 3],
        );
    }
    for (name, sign) in [("seam_a", -1.0), ("seam_b", 1.0)] {
        geom(
            name,
            [t / 2.0, g / 2.0 + t, d / 2.0],
            [sign * side_x, 0.0, zc],
            [0.0; 3],
        );
    }
    geom(
        "bottom",
        [w / 2.0 + t, g / 2.0 + t, t / 2.0],
        [0.0, 0.0, z0 - t / 2.0],
        [0.0; 3],
    );
    // The flared lips: each face and seam continues above the mouth, tilted outward.
    let (l, a) = (c.flare_length, c.flare_angle);
    let top = z0 + d;
    let (out, up) = (a.sin() * l / 2.0, a.cos() * l / 2.0);
    for (name, sign) in [("lip_front", -1.0), ("lip_back", 1.0)] {
        geom(
            name,
            [w / 2.0 + t + 2.0 * out, t / 2.0, l / 2.0],
            [0.0, sign * (face_y + out), top + up],
            [-sign * a, 0.0, 0.0],
        );
    }
    for (name, sign) in [("lip_seam_a", -1.0), ("lip_seam_b", 1.0)] {
        geom(
            name,
            [t / 2.0, g / 2.0 + t, l / 2.0],
            [sign * (side_x + out), 0.0, top + up],
            [0.0, sign * a, 0.0],
        );
    }
    s.push_str(&format!(
        "<site name=\"bag\" pos=\"{TCP_X} 0 {z0}\" size=\"0.004\" rgba=\"0 0 1 1\" group=\"3\"/>\n"
    ));
    s
}

/// The slip: a cloth composite rooted at the grasped element, in the right `link6` frame.
fn slip(c: &BaggieSceneConfig) -> String {
    let n = (c.rows * c.cols) as f64;
    // The grid's x (rows) hangs along the tool's -z, its y (columns) runs along the tool's x;
    // the grasped element sits at the tool centre point.
    format!(
        "<body name=\"slipB0_{col}\" pos=\"{TCP_X} 0 0\" xyaxes=\"0 0 -1 1 0 0\">\n\
         <composite prefix=\"slip\" type=\"cloth\" count=\"{rows} {cols} 1\" spacing=\"{sp:.6}\" \
         flatinertia=\"0.01\">\n\
         <joint kind=\"main\" stiffness=\"{k}\" damping=\"{b}\" armature=\"{arm}\"/>\n\
         <skin rgba=\"0.96 0.96 0.92 1\" inflate=\"0.0008\" subgrid=\"1\"/>\n\
         <geom type=\"sphere\" size=\"{r}\" mass=\"{m:.7}\" contype=\"2\" conaffinity=\"2\" \
         condim=\"3\" friction=\"0.4 0.005 0.0001\" solref=\"0.004 1\" rgba=\"0.96 0.96 0.92 1\"/>\n\
         </composite>\n</body>\n",
        col = c.grasp_col(),
        rows = c.rows,
        cols = c.cols,
        sp = c.spacing(),
        k = c.bend_stiffness,
        b = c.bend_damping,
        arm = c.bend_armature,
        r = c.sphere_radius,
        m = c.slip_mass / n,
    )
}

/// The scene's MJCF. Errors (a message) for a bad [`BaggieSceneConfig`] or when
/// [`super::MODEL_XML`] lacks the anchors the scene attaches to.
pub fn scene_xml(cfg: &BaggieSceneConfig) -> Result<String, String> {
    cfg.validate()?;
    let mut xml = super::MODEL_XML.to_string();
    let insert_after = |xml: &mut String, anchor: &str, with: &str| -> Result<(), String> {
        let at = xml
            .find(anchor)
            .ok_or_else(|| format!("arx5_bimanual.xml has no `{anchor}`"))?;
        xml.insert_str(at + anchor.len(), with);
        Ok(())
    };
    insert_after(
        &mut xml,
        "<default>",
        "\n    <default class=\"bag\">\n      <geom density=\"0\" contype=\"2\" conaffinity=\"2\" \
         condim=\"3\" friction=\"0.3 0.005 0.0001\" solref=\"0.004 1\" \
         rgba=\"0.8 0.9 1 0.35\"/>\n    </default>",
    )?;
    // Pyramidal cones and impratio 1, as the pill scene: the held objects are parts of the
    // hands, and the slip's contacts are many and light.
    let option = "cone=\"elliptic\" impratio=\"10\"";
    if !xml.contains(option) {
        return Err(format!("arx5_bimanual.xml has no `{option}`"));
    }
    xml = xml.replacen(option, "cone=\"pyramidal\" impratio=\"1\"", 1);
    insert_after(
        &mut xml,
        "<site name=\"right_tcp\" pos=\"0.137 0 0\" size=\"0.006\" rgba=\"0 1 0 1\" group=\"3\"/>\n",
        &slip(cfg),
    )?;
    insert_after(
        &mut xml,
        "<site name=\"left_tcp\" pos=\"0.137 0 0\" size=\"0.006\" rgba=\"0 1 0 1\" group=\"3\"/>\n",
        &bag(cfg),
    )?;
    // A camera facing the baggie's faces, for videos (not one of the robot's three).
    insert_after(
        &mut xml,
        "<camera name=\"overhead\" pos=\"0.55 0 0.9\" xyaxes=\"0 -1 0 1 0 0\" fovy=\"58\"/>\n",
        "    <camera name=\"side\" pos=\"0.31 -0.5 0.22\" xyaxes=\"1 0 0 0 0 1\" fovy=\"40\"/>\n",
    )?;
    // The home keyframe covers the arms only; the slip's hinges make it too short.
    let key_start = xml.find("<keyframe>").ok_or("no <keyframe>")?;
    let key_end = xml.find("</keyframe>").ok_or("no </keyframe>")? + "</keyframe>".len();
    xml.replace_range(key_start..key_end, "");
    Ok(xml)
}
