//! `platoon fmu export`.

use platoon::fmu::{fmu_files, policy_from_id, FmuConfig, MAX_VEHICLES};
use platoon::reconfig::{Policy, ReconfigurationPolicy};
use platoon::{report, Error};
use std::path::{Path, PathBuf};

#[derive(clap::Subcommand, Debug)]
pub enum FmuCommand {
    /// Writes an FMI 2.0 co-simulation FMU of the platoon (Linux x86-64).
    Export(ExportArgs),
}

#[derive(clap::Args, Debug)]
pub struct ExportArgs {
    /// The FMU file to write.
    #[arg(short, long)]
    out: PathBuf,
    /// Vehicles in the platoon (2 to 16, the model's limit; default 4).
    #[arg(long, value_parser = vehicles, allow_hyphen_values = true)]
    vehicles: Option<usize>,
    /// The start value of the `policy` parameter: paper, none,
    /// free-faulty-only or remove-vehicle (default paper).
    #[arg(long)]
    policy: Option<String>,
}

fn vehicles(s: &str) -> Result<usize, String> {
    let n = super::positive_u64(s)?;
    if !(2..=MAX_VEHICLES as u64).contains(&n) {
        return Err(format!("expected 2 to {MAX_VEHICLES} vehicles, got {n}"));
    }
    Ok(n as usize)
}

/// Environment variable naming the compiled cdylib.
pub const LIB_ENV: &str = "PLATOON_FMU_LIB";
const LIB_NAME: &str = "libplatoon_fmu.so";

/// The compiled FMU library: `$PLATOON_FMU_LIB`, else beside this executable.
fn find_lib() -> Result<PathBuf, Error> {
    if let Some(p) = std::env::var_os(LIB_ENV) {
        let p = PathBuf::from(p);
        if !p.is_file() {
            return Err(Error::usage(format!(
                "${LIB_ENV} {}: no such file (the FMU library, built by `cargo build --release -p platoon-fmu`)",
                p.display()
            )));
        }
        return Ok(p);
    }
    let exe = std::env::current_exe().map_err(|e| Error::io("finding this executable", e))?;
    let dir = exe.parent().unwrap_or(Path::new("."));
    // target/<profile>/platoon, or target/<profile>/deps/ for a test binary
    for d in [dir, dir.parent().unwrap_or(dir)] {
        let p = d.join(LIB_NAME);
        if p.is_file() {
            return Ok(p);
        }
    }
    Err(Error::usage(format!(
        "the FMU library {LIB_NAME} is not beside {} and ${LIB_ENV} is not set: build it with \
         `cargo build --release -p platoon-fmu` (or `cargo build -p platoon-fmu` for a debug platoon), \
         or set ${LIB_ENV}",
        exe.display()
    )))
}

/// Checks that `b` is an x86-64 ELF shared object that names `fmi2DoStep`
/// in its string tables (the file the FMU's `binaries/linux64/` needs); the
/// message says what was expected.
pub fn check_lib(b: &[u8]) -> Result<(), String> {
    const WANT: &str = "expected an ELF 64-bit x86-64 shared object";
    if b.len() < 64 || b[..4] != [0x7f, b'E', b'L', b'F'] {
        return Err(format!("not an ELF file, {WANT}"));
    }
    if b[4] != 2 || b[5] != 1 {
        return Err(format!("not a 64-bit little-endian ELF file, {WANT}"));
    }
    let e_type = u16::from_le_bytes([b[16], b[17]]);
    if e_type != 3 {
        return Err(format!(
            "ELF type {e_type}, not a shared object (ET_DYN), {WANT}"
        ));
    }
    let e_machine = u16::from_le_bytes([b[18], b[19]]);
    if e_machine != 0x3e {
        return Err(format!(
            "ELF machine {e_machine:#x}, not x86-64 (0x3e), {WANT}"
        ));
    }
    let sym = b"\0fmi2DoStep\0";
    if !b.windows(sym.len()).any(|w| w == sym) {
        return Err("does not export fmi2DoStep, expected the platoon FMU library".into());
    }
    Ok(())
}

pub fn run(c: FmuCommand) -> Result<(), Error> {
    match c {
        FmuCommand::Export(a) => export(a),
    }
}

fn export(a: ExportArgs) -> Result<(), Error> {
    let policy = match &a.policy {
        None => Policy::Paper,
        Some(p) => Policy::from_name(p).ok_or_else(|| {
            Error::usage(format!(
                "--policy '{p}': expected one of paper, none, free-faulty-only, remove-vehicle"
            ))
        })?,
    };
    let cfg = FmuConfig {
        vehicles: a.vehicles.unwrap_or(FmuConfig::default().vehicles),
        policy: policy.id(),
    };
    cfg.validate().map_err(|e| Error::usage(e.message))?;
    debug_assert!(policy_from_id(cfg.policy).is_some());
    if a.out.is_dir() {
        return Err(Error::usage(format!(
            "--out {}: a folder exists there, expected an FMU file name",
            a.out.display()
        )));
    }
    if let Some(parent) = a.out.parent().filter(|p| !p.as_os_str().is_empty()) {
        if !parent.is_dir() {
            return Err(Error::usage(format!(
                "--out {}: the folder {} does not exist",
                a.out.display(),
                parent.display()
            )));
        }
    }
    let lib_path = find_lib()?;
    let lib = std::fs::read(&lib_path)
        .map_err(|e| Error::io(format!("reading {}", lib_path.display()), e))?;
    check_lib(&lib).map_err(|m| {
        Error::usage(format!(
            "the FMU library {}: {m} (the library built by `cargo build --release -p platoon-fmu`)",
            lib_path.display()
        ))
    })?;
    let zip = report::fmu::zip_stored(&fmu_files(&cfg, lib))?;
    platoon::store::write_file_durable(&a.out, &zip)?;
    info!(
        "FMU of {} vehicles (policy {}) from {}",
        cfg.vehicles,
        policy.name(),
        lib_path.display()
    );
    println!("{}", a.out.display());
    Ok(())
}
