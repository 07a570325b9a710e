//! Generates bindings to the system MuJoCo 2.2.2 and builds the error shim.
//!
//! Looks for headers in `MUJOCO_INCLUDE_DIR` (default `/usr/include`, which holds
//! `mujoco/mujoco.h` on Debian) and for `libmujoco.so` in `MUJOCO_LIB_DIR` (default: the
//! linker's search path). Fails with a message naming the Debian packages when MuJoCo or
//! libclang is missing, and when the headers are not MuJoCo 2.2.2.

use std::env;
use std::fs;
use std::path::{Path, PathBuf};

const REQUIRED_VERSION: u32 = 222;

fn main() {
    println!("cargo:rerun-if-env-changed=MUJOCO_INCLUDE_DIR");
    println!("cargo:rerun-if-env-changed=MUJOCO_LIB_DIR");
    println!("cargo:rerun-if-changed=shim/shim.c");
    println!("cargo:rerun-if-changed=shim/shim.h");
    println!("cargo:rerun-if-changed=shim/render_shim.c");
    println!("cargo:rerun-if-changed=shim/render_shim.h");
    println!("cargo:rerun-if-changed=wrapper.h");

    let include_root = env::var_os("MUJOCO_INCLUDE_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from("/usr/include"));
    let header = find_header(&include_root);
    check_version(&header);

    if let Some(lib_dir) = env::var_os("MUJOCO_LIB_DIR") {
        println!(
            "cargo:rustc-link-search=native={}",
            PathBuf::from(lib_dir).display()
        );
    }
    println!("cargo:rustc-link-lib=dylib=mujoco");
    println!("cargo:include={}", include_root.display());

    let out = PathBuf::from(env::var_os("OUT_DIR").expect("cargo sets OUT_DIR"));
    generate_bindings(&include_root, &out);
    build_shim(&include_root);
}

/// Returns the path of `mujoco.h` under `root`, accepting both `root/mujoco/mujoco.h`
/// (Debian's layout) and `root/mujoco.h`.
fn find_header(root: &Path) -> PathBuf {
    for candidate in [root.join("mujoco").join("mujoco.h"), root.join("mujoco.h")] {
        if candidate.is_file() {
            return candidate;
        }
    }
    panic!(
        "\n\nmujoco-sys: MuJoCo headers not found (looked for mujoco/mujoco.h under {}).\n\
         Install MuJoCo 2.2.2 from Debian:  apt-get install libmujoco-dev libclang-dev\n\
         or point MUJOCO_INCLUDE_DIR at the directory that contains mujoco/mujoco.h.\n",
        root.display()
    );
}

/// Fails the build unless `mjVERSION_HEADER` in `header` is 222.
fn check_version(header: &Path) {
    let text = fs::read_to_string(header)
        .unwrap_or_else(|e| panic!("mujoco-sys: cannot read {}: {e}", header.display()));
    let version = text
        .lines()
        .find_map(|line| {
            let rest = line.trim().strip_prefix("#define mjVERSION_HEADER")?;
            rest.trim().parse::<u32>().ok()
        })
        .unwrap_or_else(|| {
            panic!(
                "mujoco-sys: {} has no mjVERSION_HEADER line",
                header.display()
            )
        });
    if version != REQUIRED_VERSION {
        panic!(
            "\n\nmujoco-sys: {} declares mjVERSION_HEADER {version}, but olx is written for \
             MuJoCo 2.2.2 (222).\nInstall Debian's libmujoco-dev (2.2.2) or set MUJOCO_INCLUDE_DIR \
             to a MuJoCo 2.2.2 include directory.\n",
            header.display()
        );
    }
}

fn generate_bindings(include_root: &Path, out: &Path) {
    let mujoco_dir = if include_root.join("mujoco").is_dir() {
        include_root.join("mujoco")
    } else {
        include_root.to_path_buf()
    };
    let bindings = bindgen::Builder::default()
        .header("wrapper.h")
        .clang_arg(format!("-I{}", include_root.display()))
        .clang_arg(format!("-I{}", mujoco_dir.display()))
        .allowlist_function("mj.*|mju_.*|mjv_.*|mjr_.*|mjd_.*|olx_shim_.*|_mjPRIVATE__set_tls_.*")
        .allowlist_type("mj.*|olx_shim_.*")
        .allowlist_var("mj.*|OLX_SHIM_.*")
        // The C API passes enums as `int`; constants keep Rust from materializing invalid enums.
        .default_enum_style(bindgen::EnumVariation::Consts)
        .derive_default(true)
        .layout_tests(false)
        .generate_comments(false)
        .generate()
        .unwrap_or_else(|e| {
            panic!(
                "\n\nmujoco-sys: bindgen failed: {e}\nbindgen needs libclang: apt-get install libclang-dev\n"
            )
        });
    bindings
        .write_to_file(out.join("bindings.rs"))
        .expect("mujoco-sys: cannot write bindings.rs");
}

fn build_shim(include_root: &Path) {
    cc::Build::new()
        .file("shim/shim.c")
        .file("shim/render_shim.c")
        .include(include_root)
        .include("shim")
        .warnings(true)
        .compile("olx_mujoco_shim");
}
