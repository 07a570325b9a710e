//! Records one Push-T episode of the Markovian scripted expert as an animated GIF.
//!
//! ```text
//! cargo run --release --example rollout_gif -- [--variant m|d] [--seed N] [--size PX]
//!     [--camera NAME] [--fps HZ] [--out PATH] [--still PATH]
//! ```
//! Defaults: variant `m`, seed 0, 128x128, camera `overhead`, 10 fps (the control rate, so
//! the GIF plays in real time), output `results/videos/pusht_<variant>_seed<N>.gif`.
//! `--still` also writes the last frame as PNG. One frame is rendered at reset and one after
//! every control step, by a renderer of its own (the env stays state-only). The GL backend
//! follows `OLX_GL=egl|osmesa`.

#[cfg(feature = "render")]
fn main() {
    if let Err(e) = run() {
        eprintln!("rollout_gif: {e}");
        std::process::exit(1);
    }
}

#[cfg(not(feature = "render"))]
fn main() {
    eprintln!("rollout_gif needs the `render` feature (on by default)");
    std::process::exit(2);
}

#[cfg(feature = "render")]
struct Args {
    variant: olx::tasks::pusht::Variant,
    seed: u64,
    size: u32,
    camera: String,
    fps: Option<f64>,
    out: Option<std::path::PathBuf>,
    still: Option<std::path::PathBuf>,
}

#[cfg(feature = "render")]
const USAGE: &str = "usage: rollout_gif [--variant m|d] [--seed N] [--size PX] [--camera NAME] \
                     [--fps HZ] [--out PATH] [--still PATH]";

#[cfg(feature = "render")]
fn parse_args() -> Result<Args, String> {
    use olx::tasks::pusht::Variant;
    let mut args = Args {
        variant: Variant::M,
        seed: 0,
        size: 128,
        camera: "overhead".into(),
        fps: None,
        out: None,
        still: None,
    };
    let mut it = std::env::args().skip(1);
    while let Some(a) = it.next() {
        let mut value = |name: &str| it.next().ok_or_else(|| format!("{name} needs a value"));
        match a.as_str() {
            "--variant" => {
                args.variant = match value("--variant")?.to_ascii_lowercase().as_str() {
                    "m" => Variant::M,
                    "d" => Variant::D,
                    other => return Err(format!("--variant must be m or d, got {other:?}")),
                }
            }
            "--seed" => args.seed = parse(&value("--seed")?, "--seed")?,
            "--size" => args.size = parse(&value("--size")?, "--size")?,
            "--camera" => args.camera = value("--camera")?,
            "--fps" => args.fps = Some(parse(&value("--fps")?, "--fps")?),
            "--out" => args.out = Some(value("--out")?.into()),
            "--still" => args.still = Some(value("--still")?.into()),
            "-h" | "--help" => return Err(USAGE.to_string()),
            other => return Err(format!("unexpected argument {other:?}\n{USAGE}")),
        }
    }
    if args.size == 0 {
        return Err("--size must be positive".into());
    }
    Ok(args)
}

#[cfg(feature = "render")]
fn parse<T: std::str::FromStr>(s: &str, name: &str) -> Result<T, String> {
    s.parse().map_err(|_| format!("{name}: cannot parse {s:?}"))
}

#[cfg(feature = "render")]
fn run() -> Result<(), Box<dyn std::error::Error>> {
    use olx::core::env::{Env, Observation};
    use olx::core::render::Renderer;
    use olx::experts::expert::Expert;
    use olx::experts::pusht::MarkovianPushExpert;
    use olx::tasks::pusht::{self, PushT, PushTConfig, Variant};
    use olx::video::GifWriter;

    let args = parse_args()?;
    let tag = match args.variant {
        Variant::M => "m",
        Variant::D => "d",
    };
    let out = args.out.clone().unwrap_or_else(|| {
        std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join(format!("results/videos/pusht_{tag}_seed{}.gif", args.seed))
    });

    let model = pusht::load_model()?;
    let config = PushTConfig::of(args.variant);
    let mut env = PushT::with_model(config.clone(), model.clone())?;
    let mut expert = MarkovianPushExpert::new(config);
    let camera = model.camera(&args.camera)?;
    let mut renderer = Renderer::new(&model, args.size, args.size)?;
    let fps = args.fps.unwrap_or(env.spec().control_hz);
    let mut gif = GifWriter::new(args.size, args.size, fps)?;

    let started = std::time::Instant::now();
    expert.reset(args.seed);
    // The Markovian expert looks at the current and the previous observation only.
    let mut history: Vec<Observation> = vec![env.reset(args.seed)?];
    let mut frame = renderer.render_rgb(env.data(), camera)?;
    gif.push(&frame)?;
    let (success, steps, failure) = loop {
        let action = expert.act(&history);
        let step = env.step(&action)?;
        frame = renderer.render_rgb(env.data(), camera)?;
        gif.push(&frame)?;
        if step.done {
            break (step.success, env.steps(), step.failure);
        }
        history.push(step.obs);
        if history.len() > 2 {
            history.remove(0);
        }
    };
    let frames = gif.frames();
    if let Some(parent) = out.parent() {
        std::fs::create_dir_all(parent)?;
    }
    gif.save(&out)?;
    if let Some(still) = &args.still {
        frame.save_png(still)?;
    }
    println!(
        "PushT-{:?} seed {}: {} after {steps} steps{}; {frames} frames {}x{} from {:?} at {fps} fps \
         in {:.2} s ({})",
        args.variant,
        args.seed,
        if success { "success" } else { "no success" },
        failure.map(|f| format!(" ({f})")).unwrap_or_default(),
        args.size,
        args.size,
        args.camera,
        started.elapsed().as_secs_f64(),
        renderer.gl_info().renderer,
    );
    println!("wrote {}", out.display());
    Ok(())
}
