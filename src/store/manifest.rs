//! `manifest.json`, the last file of a finished output folder: an identity
//! (what its writer says it is) and the SHA-256 and size of every other file,
//! so that a reader can refuse a folder whose files changed after they were
//! written.

use super::{OutputDir, LOCK_FILE};
use crate::{Error, Result};
use serde_json::{json, Value};
use std::path::Path;

/// The name of an output folder's manifest.
pub const MANIFEST: &str = "manifest.json";

/// SHA-256 (lowercase hex) and size in bytes of the file at `path`.
pub fn file_digest(path: &Path) -> std::io::Result<(String, u64)> {
    use sha2::Digest;
    let mut f = std::fs::File::open(path)?;
    let mut h = sha2::Sha256::new();
    let bytes = std::io::copy(&mut f, &mut h)?;
    Ok((
        h.finalize().iter().map(|b| format!("{b:02x}")).collect(),
        bytes,
    ))
}

/// Writes `manifest.json` into `out`'s staging folder, durably and last:
/// `schema_version` 1, the members of `identity` (a JSON object), and
/// `files`, the SHA-256 and size of every other file there (the lock file
/// aside). A folder inside the staging folder is an error.
pub fn write(out: &OutputDir, identity: Value) -> Result<()> {
    let staging = out.staging();
    let read_err = |e| Error::io(format!("reading {}", staging.display()), e);
    let mut names = Vec::new();
    for e in std::fs::read_dir(staging).map_err(read_err)? {
        let e = e.map_err(read_err)?;
        let name = e.file_name().to_string_lossy().into_owned();
        if name == MANIFEST || name == LOCK_FILE {
            continue;
        }
        if !e.file_type().map_err(read_err)?.is_file() {
            return Err(Error::Other(format!(
                "{}: unexpected entry {name} in a campaign output",
                staging.display()
            )));
        }
        names.push(name);
    }
    names.sort();
    let mut files = serde_json::Map::new();
    for name in names {
        let p = out.path(&name);
        let (sha, bytes) =
            file_digest(&p).map_err(|e| Error::io(format!("reading {}", p.display()), e))?;
        files.insert(name, json!({"sha256": sha, "bytes": bytes}));
    }
    let mut manifest = json!({ "schema_version": 1 });
    if let (Some(m), Value::Object(id)) = (manifest.as_object_mut(), identity) {
        m.extend(id);
        m.insert("files".into(), Value::Object(files));
    }
    let text = serde_json::to_vec_pretty(&manifest).map_err(|e| Error::json(MANIFEST, e))?;
    out.write_durable(MANIFEST, &text)
}

/// Verifies the folder `dir` against its `manifest.json`: `listed` first
/// checks the `files` object (what its reader needs listed), then every file
/// listed there must exist with its size and SHA-256. Returns the manifest.
/// A missing manifest, a missing or changed file is a usage error naming the
/// folder and the file; a manifest that is not JSON, an input error at its
/// line and column.
pub fn verify(
    dir: &Path,
    listed: impl Fn(&Value, &serde_json::Map<String, Value>) -> Result<()>,
) -> Result<Value> {
    let bad = Error::Usage;
    let p = dir.join(MANIFEST);
    let text = match std::fs::read_to_string(&p) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            return Err(bad(format!(
                "{}: no {MANIFEST}: not a complete campaign output (interrupted, or written by a version without manifests)",
                dir.display()
            )))
        }
        Err(e) => return Err(bad(format!("{}: {e}", p.display()))),
    };
    let v: Value = serde_json::from_str(&text).map_err(|e| Error::Input {
        path: p.clone(),
        line: e.line(),
        column: e.column(),
        message: e.to_string(),
    })?;
    let Some(files) = v["files"].as_object() else {
        return Err(bad(format!("{}: {MANIFEST} has no 'files'", dir.display())));
    };
    listed(&v, files)?;
    for (name, want) in files {
        let plain = Path::new(name)
            .file_name()
            .is_some_and(|n| n == name.as_str());
        let (Some(sha), Some(bytes)) = (want["sha256"].as_str(), want["bytes"].as_u64()) else {
            return Err(bad(format!(
                "{}: {MANIFEST}: entry {name} has no valid 'sha256' and 'bytes'",
                dir.display()
            )));
        };
        if !plain || name == MANIFEST {
            return Err(bad(format!(
                "{}: {MANIFEST}: '{name}' is not a file of this folder",
                dir.display()
            )));
        }
        let fp = dir.join(name);
        let (got, size) = match file_digest(&fp) {
            Ok(d) => d,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
                return Err(bad(format!(
                    "{}: {name} is listed in {MANIFEST} but missing",
                    dir.display()
                )))
            }
            Err(e) => return Err(bad(format!("{}: {e}", fp.display()))),
        };
        if size != bytes || got != sha {
            return Err(bad(format!(
                "{}: {name} does not match {MANIFEST} ({size} bytes, SHA-256 {got}; the manifest says {bytes} bytes, {sha}): it changed after it was written",
                dir.display()
            )));
        }
    }
    Ok(v)
}
