//! Every `.wgsl` file under `shaders/` is parsed and validated by naga.
//!
//! The rule, for files that are concatenated into kernels:
//! - a *library* file (no `@compute`/`@vertex`/`@fragment` outside comments)
//!   holds functions, structs and constants and no bindings. The library
//!   files are validated together, as one module: one may call another, and
//!   WGSL module-scope declarations are order-independent (so this also
//!   catches a name defined in two files).
//! - a *kernel* file (one with an entry point, e.g. `*_kernel.wgsl`) is
//!   validated prepended with all the library files, the way
//!   `engine::gpu::Gpu::compile` builds kernels.
//!
//! New shader files are picked up by listing the directory.
#![cfg(feature = "gpu")]

use std::path::PathBuf;

use platoon::engine::wgsl::{self, WgslFile};

fn shader_files() -> Vec<(String, String)> {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("shaders");
    let mut files: Vec<(String, String)> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .map(|entry| entry.expect("directory entry").path())
        .filter(|p| p.extension().is_some_and(|e| e == "wgsl"))
        .map(|p| {
            let text =
                std::fs::read_to_string(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
            (p.file_name().unwrap().to_string_lossy().into_owned(), text)
        })
        .collect();
    files.sort();
    files
}

fn as_wgsl<'a>(files: &[&'a (String, String)]) -> Vec<WgslFile<'a>> {
    files
        .iter()
        .map(|(name, text)| WgslFile { name, text })
        .collect()
}

#[test]
fn every_shader_file_validates() {
    let files = shader_files();
    let names: Vec<&str> = files.iter().map(|f| f.0.as_str()).collect();
    assert!(names.contains(&"rng.wgsl"), "shaders/ lists {names:?}");
    let (kernels, libraries): (Vec<_>, Vec<_>) = files
        .iter()
        .partition(|(_, text)| wgsl::has_entry_point(text));
    assert!(!kernels.is_empty(), "no kernel file among {names:?}");

    let libs = as_wgsl(&libraries);
    let mut failures = Vec::new();
    match wgsl::validate(&libs) {
        Ok(v) => assert!(
            v.module.entry_points.is_empty(),
            "library files declare an entry point"
        ),
        Err(e) => failures.push(format!("library files together: {e}")),
    }
    for kernel in &kernels {
        let mut parts = libs.clone();
        parts.extend(as_wgsl(&[kernel]));
        match wgsl::validate(&parts) {
            Ok(v) => assert!(
                !v.module.entry_points.is_empty(),
                "{}: no entry point after validation",
                kernel.0
            ),
            Err(e) => failures.push(format!("{}: {e}", kernel.0)),
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n\n"));
}

#[test]
fn the_compiled_in_sources_are_the_files() {
    let files = shader_files();
    for f in [wgsl::RNG, wgsl::RNG_TEST_KERNEL] {
        let on_disk = files
            .iter()
            .find(|(name, _)| name == f.name)
            .unwrap_or_else(|| panic!("shaders/{} missing", f.name));
        assert_eq!(on_disk.1, f.text, "{}", f.name);
    }
}

#[test]
fn a_broken_shader_is_rejected() {
    // The validator must be able to fail: a type error and a syntax error.
    let typed = WgslFile {
        name: "typed.wgsl",
        text: "fn f(x: u32) -> f32 {\n    return x;\n}\n",
    };
    let err = wgsl::validate(&[wgsl::RNG, typed]).unwrap_err().to_string();
    assert!(err.starts_with("typed.wgsl:"), "{err}");
    let syntax = WgslFile {
        name: "syntax.wgsl",
        text: "fn g() {\n    let = 1;\n}\n",
    };
    let err = wgsl::validate(&[syntax]).unwrap_err().to_string();
    assert!(err.starts_with("syntax.wgsl:2:"), "{err}");
    // A kernel calling a library function does not validate without it.
    assert!(wgsl::validate(&[wgsl::RNG_TEST_KERNEL]).is_err());
}
