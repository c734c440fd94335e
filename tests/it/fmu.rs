//! The FMU (issue 18): `platoon fmu export`'s bad input, and the exported
//! FMU checked by FMPy (python/tests/test_fmu.py) against the offline
//! scenarios. The FMU library must be built first, beside the test build of
//! the CLI: `cargo build --profile test -p platoon-fmu` (.ci/run does);
//! the FMPy checks need `$PLATOON_PYTHON` (a Python with fmpy and pytest).
//! Without either they are skipped with a note, except under CI where they fail.

use crate::common::{ci, platoon, platoon_in, tree};
use std::path::{Path, PathBuf};
use std::process::Command;

/// The FMU library beside the CLI (where `platoon fmu export` looks), if built.
fn fmu_lib() -> Option<PathBuf> {
    let exe = PathBuf::from(env!("CARGO_BIN_EXE_platoon"));
    let p = exe.parent()?.join("libplatoon_fmu.so");
    p.is_file().then_some(p)
}

fn lib_or_skip(test: &str) -> Option<PathBuf> {
    match fmu_lib() {
        Some(p) => Some(p),
        None if ci() => panic!("{test}: CI is set but the FMU library is not built (cargo build --profile test -p platoon-fmu)"),
        None => {
            eprintln!("{test}: skipped: build the FMU library first (cargo build --profile test -p platoon-fmu)");
            None
        }
    }
}

fn ok(out: &std::process::Output, what: &str) {
    assert!(
        out.status.success(),
        "{what}: {:?}\n{}\n{}",
        out.status,
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
}

/// Extra flags, environment, and what the message says.
type Case<'a> = (&'a [&'a str], &'a [(&'a str, &'a str)], &'a str);

#[test]
fn export_refuses_bad_input_and_writes_nothing() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::create_dir(dir.path().join("a-folder")).unwrap();
    let before = tree(dir.path());
    let cases: &[Case] = &[
        (&["--vehicles", "0"], &[], "--vehicles"),
        (&["--vehicles", "1"], &[], "--vehicles"),
        (&["--vehicles", "65"], &[], "--vehicles"),
        (&["--vehicles", "-3"], &[], "--vehicles"),
        (&["--vehicles", "four"], &[], "--vehicles"),
        (
            &["--vehicles", "99999999999999999999999"],
            &[],
            "--vehicles",
        ),
        (&["--policy", "bogus"], &[], "--policy"),
        (&["--policy", ""], &[], "--policy"),
        (
            &[],
            &[("PLATOON_FMU_LIB", "/nonexistent/libplatoon_fmu.so")],
            "cargo build --release -p platoon-fmu",
        ),
    ];
    for (extra, env, says) in cases {
        let mut args = vec!["fmu", "export", "--out", "p.fmu"];
        args.extend_from_slice(extra);
        let out = platoon_in(dir.path(), &args, env, None);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(says), "{args:?}: {err}");
        assert_eq!(tree(dir.path()), before, "{args:?} wrote something");
    }
    for (out_arg, says) in [
        ("a-folder", "a folder exists"),
        ("missing/p.fmu", "does not exist"),
    ] {
        let out = platoon_in(dir.path(), &["fmu", "export", "--out", out_arg], &[], None);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{out_arg}: {err}");
        assert!(
            err.contains("--out") && err.contains(says),
            "{out_arg}: {err}"
        );
        assert_eq!(tree(dir.path()), before, "{out_arg} wrote something");
    }
}

#[test]
fn export_writes_a_zip_with_the_description_and_the_library() {
    let Some(lib) = lib_or_skip("export_writes_a_zip_with_the_description_and_the_library") else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let fmu = dir.path().join("p3.fmu");
    let out = platoon(&[
        "fmu".as_ref(),
        "export".as_ref(),
        "--out".as_ref(),
        fmu.as_os_str(),
        "--vehicles".as_ref(),
        "3".as_ref(),
        "--policy".as_ref(),
        "none".as_ref(),
    ]);
    ok(&out, "export");
    let bytes = std::fs::read(&fmu).unwrap();
    let cfg = platoon::fmu::FmuConfig {
        vehicles: 3,
        policy: 1,
    };
    let md = platoon::fmu::model_description(&cfg);
    let lib = std::fs::read(lib).unwrap();
    // stored entries: each file's bytes are in the archive as they are
    for part in [md.as_bytes(), &lib[..64]] {
        assert!(bytes.windows(part.len()).any(|w| w == part));
    }
    assert!(md.contains(r#"name="veh3.wheel4.declared""#) && !md.contains("veh4."));
    assert!(md.contains(r#"name="policy""#) && md.contains(r#"<Integer start="1"/>"#));
}

/// A Python with fmpy and pytest: `$PLATOON_PYTHON`.
fn python_or_skip(test: &str) -> Option<String> {
    match std::env::var("PLATOON_PYTHON") {
        Ok(p) if !p.is_empty() => Some(p),
        _ if ci() => panic!("{test}: CI is set but PLATOON_PYTHON is not"),
        _ => {
            eprintln!("{test}: skipped: set PLATOON_PYTHON to a Python with fmpy and pytest");
            None
        }
    }
}

#[test]
fn fmpy_checks_the_fmu() {
    let test = "fmpy_checks_the_fmu";
    let Some(python) = python_or_skip(test) else {
        return;
    };
    if lib_or_skip(test).is_none() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    ok(
        &platoon_in(d, &["fmu", "export", "--out", "platoon.fmu"], &[], None),
        "export",
    );
    for name in ["faulty", "reconfigured"] {
        let args = [
            "-q",
            "scenario",
            name,
            "--precision",
            "f64",
            "--no-plots",
            "--out",
            name,
        ];
        ok(&platoon_in(d, &args, &[], None), name);
    }
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let out = Command::new(&python)
        .current_dir(d)
        .args(["-m", "pytest", "-q", "-p", "no:cacheprovider"])
        .arg(root.join("python/tests/test_fmu.py"))
        .env("PLATOON_FMU", d.join("platoon.fmu"))
        .env("PLATOON_FAULTY_CSV", d.join("faulty/timeseries.csv"))
        .env(
            "PLATOON_RECONFIGURED_CSV",
            d.join("reconfigured/timeseries.csv"),
        )
        .output()
        .expect("PLATOON_PYTHON runs");
    ok(&out, "pytest python/tests/test_fmu.py");
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("6 passed"), "{text}");
}
