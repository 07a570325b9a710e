//! Records one episode of a scripted expert as an animated GIF, on any task.
//!
//! ```text
//! cargo run --release --example rollout_gif -- [--task NAME] [--expert markovian|non_markovian]
//!     [--variant m|d] [--seed N] [--size PX] [--camera NAME] [--fps HZ] [--out PATH]
//!     [--still PATH]
//! ```
//! Defaults: task `pusht-m` (`--variant m|d` is short for `--task pusht-m|pusht-d`), the
//! Markovian expert, seed 0, 128x128, the task's video camera (`overhead` for Push-T and the
//! ARX-5 scenes, `front` for the Panda scenes, `scene_cam` for Kitchen), 10 fps, output
//! `results/videos/<task>_<expert>_seed<N>.gif`. The fps defaults to the task's control rate,
//! so the GIF plays in real time. `--still` also writes the last frame as PNG. One frame is
//! rendered at reset and one after every control step, by a renderer of its own (the env
//! stays state-only). The GL backend follows `OLX_GL=egl|osmesa`.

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
    task: olx::catalog::TaskName,
    expert: olx::catalog::ExpertName,
    seed: u64,
    size: u32,
    camera: Option<String>,
    fps: Option<f64>,
    out: Option<std::path::PathBuf>,
    still: Option<std::path::PathBuf>,
}

#[cfg(feature = "render")]
const USAGE: &str = "usage: rollout_gif [--task NAME] [--expert markovian|non_markovian] \
                     [--variant m|d] [--seed N] [--size PX] [--camera NAME] [--fps HZ] \
                     [--out PATH] [--still PATH]";

#[cfg(feature = "render")]
fn parse_args() -> Result<Args, String> {
    use olx::catalog::{ExpertName, TaskName};
    let mut args = Args {
        task: TaskName::PushTM,
        expert: ExpertName::Markovian,
        seed: 0,
        size: 128,
        camera: None,
        fps: None,
        out: None,
        still: None,
    };
    let mut it = std::env::args().skip(1);
    while let Some(a) = it.next() {
        let mut value = |name: &str| it.next().ok_or_else(|| format!("{name} needs a value"));
        match a.as_str() {
            "--task" => args.task = value("--task")?.parse().map_err(|e| format!("{e}"))?,
            "--expert" => args.expert = value("--expert")?.parse().map_err(|e| format!("{e}"))?,
            "--variant" => {
                args.task = match value("--variant")?.to_ascii_lowercase().as_str() {
                    "m" => TaskName::PushTM,
                    "d" => TaskName::PushTD,
                    other => return Err(format!("--variant must be m or d, got {other:?}")),
                }
            }
            "--seed" => args.seed = parse(&value("--seed")?, "--seed")?,
            "--size" => args.size = parse(&value("--size")?, "--size")?,
            "--camera" => args.camera = Some(value("--camera")?),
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
    use olx::video::GifWriter;

    let args = parse_args()?;
    let out = args.out.clone().unwrap_or_else(|| {
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join(format!(
            "results/videos/{}_{}_seed{}.gif",
            args.task, args.expert, args.seed
        ))
    });

    let mut env = args.task.make_env()?;
    let mut expert = args.expert.make_with(args.task, &Default::default())?;
    let model = env.data().model().clone();
    let camera_name = args
        .camera
        .clone()
        .unwrap_or_else(|| args.task.video_camera().to_string());
    let camera = model.camera(&camera_name)?;
    let mut renderer = Renderer::new(&model, args.size, args.size)?;
    let fps = args.fps.unwrap_or(env.spec().control_hz);
    let mut gif = GifWriter::new(args.size, args.size, fps)?;

    let started = std::time::Instant::now();
    expert.reset(args.seed);
    // The expert sees the episode's whole history, as in demo generation.
    let mut history: Vec<Observation> = vec![env.reset(args.seed)?];
    let mut frame = renderer.render_rgb(env.data(), camera)?;
    gif.push(&frame)?;
    let mut steps = 0;
    let (success, failure) = loop {
        let action = expert.act(&history);
        let step = env.step(&action)?;
        steps += 1;
        frame = renderer.render_rgb(env.data(), camera)?;
        gif.push(&frame)?;
        if step.done {
            break (step.success, step.failure);
        }
        history.push(step.obs);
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
        "{} ({} expert) seed {}: {} after {steps} steps{}; {frames} frames {}x{} from {:?} at \
         {fps} fps in {:.2} s ({})",
        args.task.title(),
        args.expert,
        args.seed,
        if success { "success" } else { "no success" },
        failure.map(|f| format!(" ({f})")).unwrap_or_default(),
        args.size,
        args.size,
        camera_name,
        started.elapsed().as_secs_f64(),
        out.display()
    );
    Ok(())
}
