//! The Python package (python/): its pytest suite, python/tests/test_api.py,
//! run with `$PLATOON_PYTHON` (a Python with the package installed, e.g. by
//! `pip install .`; .ci/run makes one) and `PLATOON_BIN` set to this build's
//! CLI, which the suite compares against byte for byte. Without
//! PLATOON_PYTHON the test is skipped with a note, except under CI=true,
//! where it fails.

use std::path::Path;
use std::process::Command;

#[test]
fn pytest_suite_of_the_python_package_passes() {
    let Some(python) = std::env::var_os("PLATOON_PYTHON").filter(|p| !p.is_empty()) else {
        if std::env::var("CI").as_deref() == Ok("true") {
            panic!("CI=true but PLATOON_PYTHON is not set: .ci/run installs the Python package and sets it");
        }
        eprintln!(
            "note: python_package skipped: set PLATOON_PYTHON to a Python with the package installed (pip install .)"
        );
        return;
    };
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let out = Command::new(&python)
        .args([
            "-m",
            "pytest",
            "python/tests/test_api.py",
            "-q",
            "-p",
            "no:cacheprovider",
        ])
        .current_dir(root)
        .env("PLATOON_BIN", env!("CARGO_BIN_EXE_platoon"))
        .env("PYTHONDONTWRITEBYTECODE", "1")
        .output()
        .unwrap_or_else(|e| panic!("running {}: {e}", Path::new(&python).display()));
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(
        out.status.success(),
        "pytest failed ({}):\n{text}",
        out.status
    );
    // every test ran: none skipped (PLATOON_BIN is set, polars and
    // matplotlib are installed by .ci/run)
    assert!(!text.contains("skipped"), "pytest skipped tests:\n{text}");
    eprintln!("{}", text.trim_end().lines().last().unwrap_or_default());
}
