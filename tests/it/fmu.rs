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
    assert!(text.contains("7 passed"), "{text}");
}

/// `--vehicles` is the model's range, 2 to `platoon::model::MAX_VEHICLES`:
/// inside it an FMU is written, outside it exit 2 and nothing is written.
#[test]
fn export_vehicles_is_the_models_range() {
    let Some(_) = lib_or_skip("export_vehicles_is_the_models_range") else {
        return;
    };
    let max = platoon::model::MAX_VEHICLES;
    assert_eq!(platoon::fmu::MAX_VEHICLES, max);
    let (lo, hi, over) = (max.to_string(), (max + 1).to_string(), "64".to_string());
    let cases: &[(&str, bool)] = &[
        ("0", false),
        ("1", false),
        ("2", true),
        (&lo, true),
        (&hi, false),
        (&over, max >= 64),
        ("-1", false),
        ("x", false),
    ];
    for &(n, good) in cases {
        // the export's verdict is the model's (the library initialises a platoon of n)
        if let Some(k) = n.parse::<usize>().ok().filter(|&k| k >= 2) {
            let mut p = platoon::model::Params::default();
            p.platoon.vehicles = k;
            p.platoon.initial_gaps = vec![p.platoon.initial_gaps[0]; k - 1];
            assert_eq!(p.validate().is_ok(), good, "{n}: {:?}", p.validate());
        }
        let dir = tempfile::tempdir().unwrap();
        let before = tree(dir.path());
        let out = platoon_in(
            dir.path(),
            &["fmu", "export", "--out", "p.fmu", "--vehicles", n],
            &[],
            None,
        );
        let err = String::from_utf8_lossy(&out.stderr);
        if good {
            ok(&out, n);
            let md = std::fs::read(dir.path().join("p.fmu")).unwrap();
            let last = format!("name=\"veh{n}.wheel4.declared\"");
            assert!(md.windows(last.len()).any(|w| w == last.as_bytes()), "{n}");
        } else {
            assert_eq!(out.status.code(), Some(2), "--vehicles {n}: {err}");
            assert!(err.contains("--vehicles"), "--vehicles {n}: {err}");
            assert_eq!(tree(dir.path()), before, "--vehicles {n} wrote something");
        }
    }
}

/// `$PLATOON_FMU_LIB` must be an x86-64 ELF shared object exporting
/// `fmi2DoStep`; anything else: exit 2 naming the file, nothing written.
#[test]
fn export_refuses_a_library_that_is_not_one() {
    let Some(lib) = lib_or_skip("export_refuses_a_library_that_is_not_one") else {
        return;
    };
    let real = std::fs::read(lib).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let patched = |at: usize, bytes: &[u8]| {
        let mut b = real.clone();
        b[at..at + bytes.len()].copy_from_slice(bytes);
        b
    };
    let no_symbol = {
        let mut b = real.clone();
        let s = b"\0fmi2DoStep\0";
        let mut i = 0;
        while i + s.len() <= b.len() {
            if &b[i..i + s.len()] == s {
                b[i + 1] = b'X';
            }
            i += 1;
        }
        b
    };
    let cases: Vec<(&str, Vec<u8>, &str)> = vec![
        ("junk.txt", b"not a library\n".to_vec(), "not an ELF file"),
        ("empty.so", Vec::new(), "not an ELF file"),
        ("elf32.so", patched(4, &[1]), "64-bit"),
        ("big-endian.so", patched(5, &[2]), "little-endian"),
        ("exec.so", patched(16, &[2, 0]), "shared object"),
        ("arm.so", patched(18, &[0xb7, 0]), "x86-64"),
        ("other.so", no_symbol, "fmi2DoStep"),
    ];
    for (name, bytes, _) in &cases {
        std::fs::write(dir.path().join(name), bytes).unwrap();
    }
    std::fs::create_dir(dir.path().join("w")).unwrap();
    let w = dir.path().join("w");
    let before = tree(&w);
    for (name, _, says) in &cases {
        let path = dir.path().join(name);
        let path = path.to_str().unwrap();
        let out = platoon_in(
            &w,
            &["fmu", "export", "--out", "p.fmu"],
            &[("PLATOON_FMU_LIB", path)],
            None,
        );
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{name}: {err}");
        assert!(err.contains(path) && err.contains(says), "{name}: {err}");
        assert_eq!(tree(&w), before, "{name} wrote something");
    }
}
