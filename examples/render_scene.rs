//! Loads a MuJoCo scene, simulates it for about a second and writes one rendered frame as PNG.
//!
//! ```text
//! cargo run --release --example render_scene -- [SCENE.xml] [--out PATH] [--camera NAME]
//!     [--width W] [--height H] [--seconds S] [--depth PATH] [--shadows]
//! ```
//! Defaults: `models/render_test.xml`, camera `front` (else the model's first camera, else a
//! free camera over the whole scene), 320x240 (clipped to the model's offscreen buffer), 1 s,
//! output `target/render_scene.png`. `--depth` also writes the depth image (16-bit PNG, mm).
//! The GL backend follows `OLX_GL=egl|osmesa` (default: EGL, else OSMesa).

#[cfg(feature = "render")]
fn main() {
    if let Err(e) = run() {
        eprintln!("render_scene: {e}");
        std::process::exit(1);
    }
}

#[cfg(not(feature = "render"))]
fn main() {
    eprintln!("render_scene needs the `render` feature (on by default)");
    std::process::exit(2);
}

#[cfg(feature = "render")]
struct Args {
    scene: std::path::PathBuf,
    out: std::path::PathBuf,
    depth: Option<std::path::PathBuf>,
    camera: Option<String>,
    width: Option<u32>,
    height: Option<u32>,
    seconds: f64,
    shadows: bool,
}

#[cfg(feature = "render")]
fn parse_args() -> Result<Args, String> {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let mut args = Args {
        scene: root.join("models/render_test.xml"),
        out: root.join("target/render_scene.png"),
        depth: None,
        camera: None,
        width: None,
        height: None,
        seconds: 1.0,
        shadows: false,
    };
    let mut it = std::env::args().skip(1);
    let mut scene_set = false;
    while let Some(a) = it.next() {
        let mut value = |name: &str| it.next().ok_or_else(|| format!("{name} needs a value"));
        match a.as_str() {
            "--out" => args.out = value("--out")?.into(),
            "--depth" => args.depth = Some(value("--depth")?.into()),
            "--camera" => args.camera = Some(value("--camera")?),
            "--width" => args.width = Some(parse(&value("--width")?, "--width")?),
            "--height" => args.height = Some(parse(&value("--height")?, "--height")?),
            "--seconds" => args.seconds = parse(&value("--seconds")?, "--seconds")?,
            "--shadows" => args.shadows = true,
            "-h" | "--help" => {
                return Err(
                    "usage: render_scene [SCENE.xml] [--out PATH] [--camera NAME] \
                     [--width W] [--height H] [--seconds S] [--depth PATH] [--shadows]"
                        .to_string(),
                )
            }
            s if s.starts_with("--") => return Err(format!("unknown option {s} (try --help)")),
            s if !scene_set => {
                args.scene = s.into();
                scene_set = true;
            }
            s => {
                return Err(format!(
                    "unexpected argument {s:?} (one scene path at most)"
                ))
            }
        }
    }
    if !(args.seconds.is_finite() && args.seconds >= 0.0) {
        return Err(format!("--seconds must be >= 0, got {}", args.seconds));
    }
    Ok(args)
}

#[cfg(feature = "render")]
fn parse<T: std::str::FromStr>(s: &str, name: &str) -> Result<T, String> {
    s.parse().map_err(|_| format!("{name}: cannot parse {s:?}"))
}

#[cfg(feature = "render")]
fn run() -> Result<(), Box<dyn std::error::Error>> {
    use std::sync::Arc;

    use olx_core::mj::{CameraId, Data, Model};
    use olx_core::render::{Camera, FreeCamera, RenderOptions, Renderer};

    let args = parse_args()?;
    let model = Arc::new(Model::from_xml_path(&args.scene)?);
    for w in model.warnings() {
        eprintln!("MuJoCo warning: {w}");
    }
    let mut data = Data::new(&model)?;
    let steps = (args.seconds / model.timestep()).round() as usize;
    for _ in 0..steps {
        data.step()?;
    }
    data.forward()?;

    let camera: Camera = match &args.camera {
        Some(name) => model.camera(name)?.into(),
        None => match model.camera("front") {
            Ok(id) => id.into(),
            Err(_) => match model.id_at::<CameraId>(0) {
                Ok(id) => id.into(),
                Err(_) => FreeCamera::overview(&model).into(),
            },
        },
    };
    let width = args.width.unwrap_or(320.min(model.offwidth() as u32));
    let height = args.height.unwrap_or(240.min(model.offheight() as u32));
    let options = RenderOptions {
        shadows: args.shadows,
        ..RenderOptions::default()
    };
    let mut renderer = Renderer::with_options(&model, width, height, options)?;
    let (rgb, depth) = renderer.render_rgbd(&data, camera)?;
    if let Some(parent) = args.out.parent() {
        std::fs::create_dir_all(parent)?;
    }
    rgb.save_png(&args.out)?;
    let info = renderer.gl_info();
    println!(
        "rendered {} after {:.3} s ({} steps) from {:?}, {}x{}, via {} / {}",
        args.scene.display(),
        data.time(),
        steps,
        camera,
        width,
        height,
        info.platform,
        info.renderer
    );
    println!("wrote {}", args.out.display());
    if let Some(path) = &args.depth {
        depth.save_png_mm(path)?;
        println!("wrote {} (depth, 16-bit millimeters)", path.display());
    }
    for w in renderer.take_warnings() {
        eprintln!("MuJoCo warning: {w}");
    }
    Ok(())
}
