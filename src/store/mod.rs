//! Where results are kept: the output folder and every file operation that
//! creates, renames or removes something (only this room does; the layer
//! test holds it), durable writes, the names of output folders, the lock of
//! a resumable folder, the manifest, and the text of a number in every file.
//!
//! Results are staged in a hidden sibling folder and moved into place at the
//! end ([`OutputDir`]), so a failed or interrupted run never leaves a
//! half-written result file under its final name.

pub mod manifest;

use crate::{Error, Invalid, Names, Result};
use std::fs;
use std::io::Write;
use std::path::{Path, PathBuf};

/// A results folder written through a staging folder.
pub struct OutputDir {
    final_dir: PathBuf,
    staging: PathBuf,
    committed: bool,
    /// Keep the staging folder when dropped uncommitted (resumable runs).
    keep: bool,
    /// The staging folder itself, opened and exclusively locked (resumable
    /// folders, whose name is fixed); released when this value is dropped.
    lock: Option<fs::File>,
    /// How the messages name the output folder's argument.
    names: Names,
}

/// The file in a locked staging folder that names the process holding it.
pub const LOCK_FILE: &str = ".lock";

/// Locks `staging` (an advisory `flock` on the folder itself, so that the
/// lock stays on the folder when it is renamed into place) without waiting;
/// a folder locked by another process is an error naming its PID.
fn lock_staging(staging: &Path, out: &Path, names: Names) -> Result<fs::File> {
    let what = |e| Error::io(format!("locking {}", staging.display()), e);
    let dir = fs::File::open(staging).map_err(what)?;
    match dir.try_lock() {
        Ok(()) => Ok(dir),
        Err(fs::TryLockError::WouldBlock) => {
            // the holder writes its PID right after taking the lock
            let mut pid = String::new();
            for _ in 0..40 {
                pid = fs::read_to_string(staging.join(LOCK_FILE))
                    .unwrap_or_default()
                    .trim()
                    .to_string();
                if !pid.is_empty() {
                    break;
                }
                std::thread::sleep(std::time::Duration::from_millis(25));
            }
            if pid.is_empty() {
                pid = "unknown".into();
            }
            Err(Error::usage(format!(
                "{}{}: in use by PID {pid} (its staging folder {} is locked); wait for it to finish or stop it",
                names.out,
                out.display(),
                staging.display()
            )))
        }
        Err(fs::TryLockError::Error(e)) => Err(what(e)),
    }
}

/// True when `dir` is a folder with nothing in it.
fn is_empty_dir(dir: &Path) -> bool {
    fs::read_dir(dir).is_ok_and(|mut d| d.next().is_none())
}

/// Checks, before any work, that `--out dir` can receive results: it does
/// not exist or is an empty folder ([`OutputDir::commit`] refuses anything
/// else, so this only says so early).
pub fn check_out_free(dir: &Path) -> Result<()> {
    check_out_free_named(dir, Names::CLI)
}

/// [`check_out_free`], the error naming the output folder's argument as
/// `names` spells it.
pub fn check_out_free_named(dir: &Path, names: Names) -> Result<()> {
    if dir.exists() && !is_empty_dir(dir) {
        return Err(Error::usage(format!(
            "{}{}: exists and is not an empty folder; results are never written beside other files",
            names.out,
            dir.display()
        )));
    }
    Ok(())
}

fn split_out(dir: &Path) -> Result<(PathBuf, String)> {
    let parent = match dir.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    };
    fs::create_dir_all(&parent)
        .map_err(|e| Error::io(format!("creating {}", parent.display()), e))?;
    let name = dir
        .file_name()
        .ok_or_else(|| Error::usage(format!("--out {}: not a folder name", dir.display())))?
        .to_string_lossy()
        .into_owned();
    Ok((parent, name))
}

impl OutputDir {
    /// Creates the staging folder next to `dir` (nothing appears under `dir` yet).
    pub fn create(dir: &Path) -> Result<Self> {
        Self::create_named(dir, Names::CLI)
    }

    /// [`OutputDir::create`], its messages naming the output folder's
    /// argument as `names` spells it.
    pub fn create_named(dir: &Path, names: Names) -> Result<Self> {
        let (parent, name) = split_out(dir)?;
        let staging = parent.join(format!(".{name}.partial-{}", std::process::id()));
        if staging.exists() {
            fs::remove_dir_all(&staging)
                .map_err(|e| Error::io(format!("clearing {}", staging.display()), e))?;
        }
        fs::create_dir_all(&staging)
            .map_err(|e| Error::io(format!("creating {}", staging.display()), e))?;
        Ok(OutputDir {
            final_dir: dir.to_path_buf(),
            staging,
            committed: false,
            keep: false,
            lock: None,
            names,
        })
    }

    /// The staging folder [`OutputDir::resumable`] uses for `dir`
    /// (`.NAME.partial` beside it); nothing is created.
    pub fn staging_of(dir: &Path) -> Result<PathBuf> {
        let (parent, name) = split_out(dir)?;
        Ok(parent.join(format!(".{name}.partial")))
    }

    /// A staging folder with a fixed name (`.NAME.partial`) that survives an
    /// interruption, so that `--resume` can continue from its complete chunks.
    /// The folder is locked for as long as this value lives ([`LOCK_FILE`]
    /// names the holder's PID): a second process on the same folder is
    /// refused ("in use by PID N") before it touches anything. Without
    /// `resume`, a leftover partial folder is then cleared.
    pub fn resumable(dir: &Path, resume: bool) -> Result<Self> {
        Self::resumable_named(dir, resume, Names::CLI)
    }

    /// [`OutputDir::resumable`], its messages naming the output folder's
    /// argument as `names` spells it.
    pub fn resumable_named(dir: &Path, resume: bool, names: Names) -> Result<Self> {
        let (parent, name) = split_out(dir)?;
        let staging = parent.join(format!(".{name}.partial"));
        fs::create_dir_all(&staging)
            .map_err(|e| Error::io(format!("creating {}", staging.display()), e))?;
        let lock = lock_staging(&staging, dir, names)?;
        if !resume {
            let entries = fs::read_dir(&staging)
                .map_err(|e| Error::io(format!("clearing {}", staging.display()), e))?;
            for entry in entries {
                let p = entry
                    .map_err(|e| Error::io(format!("clearing {}", staging.display()), e))?
                    .path();
                let r = if p.is_dir() {
                    fs::remove_dir_all(&p)
                } else {
                    fs::remove_file(&p)
                };
                r.map_err(|e| Error::io(format!("clearing {}", p.display()), e))?;
            }
        }
        fs::write(staging.join(LOCK_FILE), format!("{}\n", std::process::id()))
            .map_err(|e| Error::io(format!("writing {}", staging.display()), e))?;
        Ok(OutputDir {
            final_dir: dir.to_path_buf(),
            staging,
            committed: false,
            keep: true,
            lock: Some(lock),
            names,
        })
    }

    /// The final folder.
    pub fn final_dir(&self) -> &Path {
        &self.final_dir
    }

    /// The staging folder.
    pub fn staging(&self) -> &Path {
        &self.staging
    }

    /// Writes `file` durably: a temporary name, fsync, rename, fsync of the folder.
    pub fn write_durable(&self, file: &str, bytes: &[u8]) -> Result<()> {
        let tmp = self.path(&format!("{file}.tmp"));
        {
            let mut f = fs::File::create(&tmp)
                .map_err(|e| Error::io(format!("writing {}", tmp.display()), e))?;
            f.write_all(bytes)
                .and_then(|_| f.sync_all())
                .map_err(|e| Error::io(format!("writing {}", tmp.display()), e))?;
        }
        let to = self.path(file);
        fs::rename(&tmp, &to).map_err(|e| Error::io(format!("renaming {}", to.display()), e))?;
        if let Some(parent) = to.parent() {
            if let Ok(d) = fs::File::open(parent) {
                let _ = d.sync_all();
            }
        }
        Ok(())
    }

    /// Path of a file inside the staging folder.
    pub fn path(&self, file: &str) -> PathBuf {
        self.staging.join(file)
    }

    /// Writes a whole file into the staging folder.
    pub fn write(&self, file: &str, bytes: &[u8]) -> Result<()> {
        let p = self.path(file);
        let mut f =
            fs::File::create(&p).map_err(|e| Error::io(format!("writing {}", p.display()), e))?;
        f.write_all(bytes)
            .and_then(|_| f.sync_all())
            .map_err(|e| Error::io(format!("writing {}", p.display()), e))
    }

    /// Creates (or truncates) `file` in the staging folder for a streamed
    /// write; the caller syncs it when complete.
    pub fn create_file(&self, file: &str) -> Result<fs::File> {
        let p = self.path(file);
        fs::File::create(&p).map_err(|e| Error::io(format!("creating {}", p.display()), e))
    }

    /// Creates the folder `name` (and its parents) in the staging folder;
    /// `what` names it in an error.
    pub fn make_dir(&self, name: &str, what: &str) -> Result<()> {
        fs::create_dir_all(self.path(name)).map_err(|e| Error::io(format!("creating {what}"), e))
    }

    /// Removes the folder `name` of the staging folder with all it holds;
    /// `what` names it in an error.
    pub fn remove_dir(&self, name: &str, what: &str) -> Result<()> {
        fs::remove_dir_all(self.path(name)).map_err(|e| Error::io(what, e))
    }

    /// Removes the file `name` of the staging folder; `what` names it in an
    /// error.
    pub fn remove_file(&self, name: &str, what: &str) -> Result<()> {
        fs::remove_file(self.path(name)).map_err(|e| Error::io(what, e))
    }

    /// Moves every staged file to its final name; returns the final folder.
    ///
    /// The final folder must not exist or be empty: results are never
    /// written beside (or over) files already there. The staged folder is
    /// renamed into place in one step where it can be; where it cannot (an
    /// existing empty folder on another file system, a mount point) the
    /// files are moved one by one, `manifest.json` last.
    pub fn commit(mut self) -> Result<PathBuf> {
        if self.lock.is_some() {
            let _ = fs::remove_file(self.path(LOCK_FILE));
        }
        let out = self.names.out;
        let refuse = |d: &Path| {
            Error::usage(format!(
                "{out}{}: the folder exists and is not empty; nothing was written into it",
                d.display()
            ))
        };
        if self.final_dir.exists() && !is_empty_dir(&self.final_dir) {
            return Err(refuse(&self.final_dir));
        }
        if let Err(e) = fs::rename(&self.staging, &self.final_dir) {
            if !is_empty_dir(&self.final_dir) {
                return Err(if self.final_dir.exists() {
                    refuse(&self.final_dir)
                } else {
                    Error::io(format!("moving results to {}", self.final_dir.display()), e)
                });
            }
            let mut entries: Vec<PathBuf> = fs::read_dir(&self.staging)
                .and_then(|d| d.map(|e| e.map(|e| e.path())).collect())
                .map_err(|e| Error::io("reading staging folder", e))?;
            entries.sort_by_key(|p| p.file_name().is_some_and(|n| n == "manifest.json"));
            for from in entries {
                let to = self.final_dir.join(from.file_name().unwrap_or_default());
                fs::rename(&from, &to)
                    .map_err(|e| Error::io(format!("moving {}", to.display()), e))?;
            }
            let _ = fs::remove_dir(&self.staging);
        }
        self.committed = true;
        Ok(self.final_dir.clone())
    }
}

impl Drop for OutputDir {
    fn drop(&mut self) {
        if !self.committed && !self.keep {
            let _ = fs::remove_dir_all(&self.staging);
        } else if !self.committed && self.lock.is_some() {
            // a kept staging folder: leave it as it was, without our PID
            let _ = fs::remove_file(self.path(LOCK_FILE));
        }
    }
}

/// Longest name of a default output folder's prefix (a campaign `name`).
pub const MAX_OUTPUT_NAME: usize = 64;

/// Checks a name that prefixes a default output folder (a campaign `name`):
/// 1 to [`MAX_OUTPUT_NAME`] ASCII letters, digits, `_`, `-` and `.`, not
/// starting with `.` or `-`, so that the folder stays one level under
/// `results/`. The message says what is expected.
pub fn check_output_name(name: &str) -> std::result::Result<(), Invalid> {
    let bad = |m: String| Err(Invalid::new("name", m));
    let ok_char = |c: char| c.is_ascii_alphanumeric() || matches!(c, '_' | '-' | '.');
    if name.is_empty() {
        return bad("must not be empty (it names the output folder under results/)".into());
    }
    if name.len() > MAX_OUTPUT_NAME {
        return bad(format!(
            "{} characters, at most {MAX_OUTPUT_NAME} (it names the output folder under results/)",
            name.len()
        ));
    }
    if let Some(c) = name.chars().find(|&c| !ok_char(c)) {
        return bad(format!(
            "'{name}' has the character {c:?}; a name is made of ASCII letters, digits, '_', '-' \
             and '.' (it names the output folder under results/)"
        ));
    }
    if name.starts_with('.') || name.starts_with('-') {
        return bad(format!(
            "'{name}' must not start with '.' or '-' (it names the output folder under results/)"
        ));
    }
    Ok(())
}

/// Checks an `--out` folder before any work: not empty, and neither it nor
/// a folder above it is an existing file. Errors are usage errors naming
/// `--out`.
pub fn check_out_dir(dir: &Path) -> Result<()> {
    check_out_dir_named(dir, Names::CLI)
}

/// [`check_out_dir`], the errors naming the output folder's argument as
/// `names` spells it (`--out`, `out=`).
pub fn check_out_dir_named(dir: &Path, names: Names) -> Result<()> {
    let out = names.out;
    if dir.as_os_str().is_empty() || dir.file_name().is_none() {
        return Err(Error::usage(format!(
            "{out}'{}': expected a folder name",
            dir.display()
        )));
    }
    for a in dir.ancestors() {
        if a.as_os_str().is_empty() {
            continue;
        }
        if a.exists() && !a.is_dir() {
            return Err(Error::usage(if a == dir {
                format!(
                    "{out}{}: a file exists there, expected a folder",
                    dir.display()
                )
            } else {
                format!(
                    "{out}{}: {} is a file, not a folder",
                    dir.display(),
                    a.display()
                )
            }));
        }
    }
    Ok(())
}

/// `results/<prefix>-YYYYMMDD-HHMMSS` (UTC), the default `--out`. A prefix
/// that [`check_output_name`] refuses (callers check it first) is replaced
/// by `run`, so the folder stays under `results/`.
pub fn default_out_dir(prefix: &str) -> PathBuf {
    let prefix = if check_output_name(prefix).is_ok() {
        prefix
    } else {
        "run"
    };
    let secs = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs())
        .unwrap_or(0);
    let (days, rem) = (secs / 86400, secs % 86400);
    // civil-from-days (H. Hinnant)
    let z = days as i64 + 719468;
    let era = z.div_euclid(146097);
    let doe = z - era * 146097;
    let yoe = (doe - doe / 1460 + doe / 36524 - doe / 146096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + if m <= 2 { 1 } else { 0 };
    let base = format!(
        "{prefix}-{y:04}{m:02}{d:02}-{:02}{:02}{:02}",
        rem / 3600,
        rem % 3600 / 60,
        rem % 60
    );
    let mut p = PathBuf::from("results").join(&base);
    let mut k = 1;
    while p.exists() {
        k += 1;
        p = PathBuf::from("results").join(format!("{base}-{k}"));
    }
    p
}

/// The text of a number in every file the engine writes (CSV, and the
/// values of summary.csv and points.csv): the shortest form that reads back
/// to the same `f64`, empty for NaN.
pub fn csv_number(x: f64) -> String {
    if x.is_nan() {
        String::new()
    } else {
        format!("{x}")
    }
}

/// Writes `bytes` to `path` durably: beside it under a temporary name,
/// fsync, rename; nothing at `path` on failure.
pub fn write_file_durable(path: &Path, bytes: &[u8]) -> Result<()> {
    let name = path
        .file_name()
        .ok_or_else(|| Error::usage(format!("--out '{}': expected a file name", path.display())))?;
    let tmp = path.with_file_name(format!(".{}.tmp", name.to_string_lossy()));
    let written = (|| {
        let mut f = fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
        fs::rename(&tmp, path)
    })();
    if let Err(e) = written {
        let _ = fs::remove_file(&tmp);
        return Err(Error::io(format!("writing {}", path.display()), e));
    }
    if let Some(d) = path.parent().and_then(|p| {
        fs::File::open(if p.as_os_str().is_empty() {
            Path::new(".")
        } else {
            p
        })
        .ok()
    }) {
        let _ = d.sync_all();
    }
    Ok(())
}
