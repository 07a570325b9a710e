//! Offscreen rendering throughput: frames/s of `Renderer::render_rgb` (and RGB + depth, and
//! with shadows) at 96x96 and 224x224 on `models/render_test.xml` (floor, 3 free bodies, a
//! pendulum; 6 geoms), against a baseline measured in the same run: the raw MuJoCo loop
//! (`mjv_updateScene` + `mjr_render` + `mjr_readPixels` through `mujoco-sys`, no row flip, no
//! copy, no checks) on a context of the same backend.
//!
//! ```text
//! cargo run --release --example bench_render -- [--seconds S] [SCENE.xml]
//! ```
//! Each configuration gets about S seconds (default 3), split into 5 interleaved rounds.
//! The backend follows `OLX_GL=egl|osmesa` (default EGL, else OSMesa).

#[cfg(not(feature = "render"))]
fn main() {
    eprintln!("bench_render needs the `render` feature (on by default)");
    std::process::exit(2);
}

#[cfg(feature = "render")]
fn main() {
    if let Err(e) = bench::run() {
        eprintln!("bench_render: {e}");
        std::process::exit(1);
    }
}

#[cfg(feature = "render")]
mod bench {
    use std::os::raw::{c_char, c_int};
    use std::sync::Arc;
    use std::time::{Duration, Instant};

    use olx_core::mj::{sys, Data, Model};
    use olx_core::render::{Backend, Camera, RenderOptions, Renderer};

    /// Runs `frame` repeatedly for about `seconds` (after 3 warm-up frames); frames/s.
    fn rate(seconds: f64, mut frame: impl FnMut()) -> f64 {
        for _ in 0..3 {
            frame();
        }
        let budget = Duration::from_secs_f64(seconds);
        let start = Instant::now();
        let mut n = 0u64;
        while start.elapsed() < budget || n < 5 {
            frame();
            n += 1;
        }
        n as f64 / start.elapsed().as_secs_f64()
    }

    /// The raw MuJoCo render loop, on its own context of `backend`.
    struct Raw {
        gl: *mut sys::olx_shim_gl,
        scene: Box<sys::mjvScene>,
        context: Box<sys::mjrContext>,
        option: Box<sys::mjvOption>,
        camera: sys::mjvCamera,
        rgb: Vec<u8>,
        width: i32,
        height: i32,
    }

    impl Raw {
        fn new(
            model: &Model,
            backend: Backend,
            camera: usize,
            width: i32,
            height: i32,
        ) -> Result<Raw, String> {
            let mut msg = vec![0 as c_char; 1024];
            let code: c_int = if backend == Backend::OsMesa { 2 } else { 1 };
            let m = model.as_raw();
            // SAFETY: plain MuJoCo/shim setup calls on freshly defaulted structs; the new GL
            // context is current on this thread; a MuJoCo error here is caught by the shim.
            unsafe {
                let gl = sys::olx_shim_gl_create(code, width, height, msg.as_mut_ptr(), 1024);
                if gl.is_null() {
                    return Err(format!("raw GL context: {}", cstr(&msg)));
                }
                let mut raw = Raw {
                    gl,
                    scene: Box::default(),
                    context: Box::default(),
                    option: Box::default(),
                    camera: sys::mjvCamera::default(),
                    rgb: vec![0; (width * height * 3) as usize],
                    width,
                    height,
                };
                sys::mjv_defaultScene(raw.scene.as_mut());
                sys::mjv_defaultOption(raw.option.as_mut());
                sys::mjr_defaultContext(raw.context.as_mut());
                sys::mjv_defaultCamera(&mut raw.camera);
                sys::mjv_makeScene(m, raw.scene.as_mut(), 1000);
                raw.scene.flags[sys::mjtRndFlag__mjRND_SHADOW as usize] = 0;
                let rc = sys::olx_shim_mjr_make_context(
                    m,
                    raw.context.as_mut(),
                    100,
                    0,
                    msg.as_mut_ptr(),
                    1024,
                );
                if rc & 1 != 0 {
                    return Err(format!("raw mjr_makeContext: {}", cstr(&msg)));
                }
                raw.camera.type_ = sys::mjtCamera__mjCAMERA_FIXED as c_int;
                raw.camera.fixedcamid = camera as c_int;
                Ok(raw)
            }
        }

        fn frame(&mut self, model: &Model, data: &Data) {
            let vp = sys::mjrRect {
                left: 0,
                bottom: 0,
                width: self.width,
                height: self.height,
            };
            // SAFETY: this context is current (made current below), scene/context belong to
            // `model`, the buffer holds width*height*3 bytes, and the data is not used elsewhere.
            unsafe {
                let mut msg = [0 as c_char; 256];
                sys::olx_shim_gl_make_current(self.gl, msg.as_mut_ptr(), 256);
                sys::mjv_updateScene(
                    model.as_raw(),
                    data.as_raw() as *mut sys::mjData,
                    self.option.as_ref(),
                    std::ptr::null(),
                    &mut self.camera,
                    sys::mjtCatBit__mjCAT_ALL as c_int,
                    self.scene.as_mut(),
                );
                sys::mjr_render(vp, self.scene.as_mut(), self.context.as_ref());
                sys::mjr_readPixels(
                    self.rgb.as_mut_ptr(),
                    std::ptr::null_mut(),
                    vp,
                    self.context.as_ref(),
                );
            }
        }
    }

    impl Drop for Raw {
        fn drop(&mut self) {
            // SAFETY: frees what new() made, with its context current, once.
            unsafe {
                let mut msg = [0 as c_char; 256];
                sys::olx_shim_gl_make_current(self.gl, msg.as_mut_ptr(), 256);
                sys::mjr_freeContext(self.context.as_mut());
                sys::mjv_freeScene(self.scene.as_mut());
                sys::olx_shim_gl_destroy(self.gl);
            }
        }
    }

    fn cstr(buf: &[c_char]) -> String {
        let bytes: Vec<u8> = buf
            .iter()
            .take_while(|&&c| c != 0)
            .map(|&c| c as u8)
            .collect();
        String::from_utf8_lossy(&bytes).into_owned()
    }

    pub fn run() -> Result<(), Box<dyn std::error::Error>> {
        let mut seconds = 3.0;
        let mut scene = std::path::PathBuf::from(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/models/render_test.xml"
        ));
        let mut it = std::env::args().skip(1);
        while let Some(a) = it.next() {
            match a.as_str() {
                "--seconds" => {
                    seconds = it.next().ok_or("--seconds needs a value")?.parse()?;
                }
                s if s.starts_with("--") => return Err(format!("unknown option {s}").into()),
                s => scene = s.into(),
            }
        }
        let model = Arc::new(Model::from_xml_path(&scene)?);
        let mut data = Data::new(&model)?;
        for _ in 0..250 {
            data.step()?;
        }
        let cam = model.camera("front")?;
        let camera = Camera::Fixed(cam);

        println!(
            "scene {} ({} geoms), camera \"front\", {seconds} s per configuration",
            scene.display(),
            model.ngeom()
        );
        // Configurations are measured in interleaved rounds and the median is reported, so
        // load changes on a shared machine hit all of them alike.
        const ROUNDS: usize = 5;
        let slice = seconds / ROUNDS as f64;
        let mut first = true;
        for &(w, h) in &[(96u32, 96u32), (224, 224)] {
            let mut plain = Renderer::new(&model, w, h)?;
            if first {
                let info = plain.gl_info();
                println!(
                    "GL: {:?} | {} | {} | {}",
                    info.backend, info.platform, info.renderer, info.version
                );
                println!("| size | what | frames/s (median of {ROUNDS}) | ratio to raw |");
                println!("|---|---|---|---|");
                first = false;
            }
            let backend = plain.gl_info().backend;
            let mut raw = Raw::new(&model, backend, cam.index(), w as i32, h as i32)?;
            let options = RenderOptions {
                shadows: true,
                ..RenderOptions::default()
            };
            let mut shadowed = Renderer::with_options(&model, w, h, options)?;
            let mut rounds: Vec<[f64; 4]> = Vec::with_capacity(ROUNDS);
            for _ in 0..ROUNDS {
                let raw_fps = rate(slice, || raw.frame(&model, &data));
                let rgb_fps = rate(slice, || {
                    plain.render_rgb(&data, camera).expect("render_rgb");
                });
                let rgbd_fps = rate(slice, || {
                    plain.render_rgbd(&data, camera).expect("render_rgbd");
                });
                let shadow_fps = rate(slice, || {
                    shadowed.render_rgb(&data, camera).expect("render_rgb");
                });
                rounds.push([raw_fps, rgb_fps, rgbd_fps, shadow_fps]);
            }
            let med: Vec<f64> = (0..4)
                .map(|k| {
                    let mut v: Vec<f64> = rounds.iter().map(|r| r[k]).collect();
                    v.sort_by(|a, b| a.total_cmp(b));
                    v[v.len() / 2]
                })
                .collect();
            let names = [
                "raw mjv_updateScene+mjr_render+mjr_readPixels (baseline)",
                "Renderer::render_rgb",
                "Renderer::render_rgbd (rgb + linear depth)",
                "Renderer::render_rgb, shadows on (shadowsize 1024)",
            ];
            for (name, f) in names.iter().zip(&med) {
                println!("| {w}x{h} | {name} | {f:.0} | {:.2} |", f / med[0]);
            }
        }
        Ok(())
    }
}
