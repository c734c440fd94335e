//! Results never lost, never forged: shard manifests verified by merge,
//! merge and resume that never write into folders that are not theirs, one
//! process per output folder, Ctrl-C (exit 130) and resume, escaped reports,
//! and the adapters `devices` lists.

use crate::common::{self, *};

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Output;
use std::time::{Duration, Instant};

fn text(o: &Output) -> String {
    format!(
        "status {:?}\nstdout:\n{}\nstderr:\n{}",
        o.status.code(),
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

fn run_ok(file: &str, out: &Path, extra: &[&str]) -> Output {
    let o = platoon(&run_args(file, out, extra));
    assert_eq!(o.status.code(), Some(0), "{}", text(&o));
    o
}

fn merge(dirs: &[PathBuf], out: &Path) -> Output {
    let mut args: Vec<String> = vec!["campaign".into(), "merge".into()];
    args.extend(dirs.iter().map(|d| d.to_str().unwrap().to_string()));
    args.extend(["--out".into(), out.to_str().unwrap().to_string()]);
    platoon(&args)
}

/// Every file under `dir` (hidden ones too) with its bytes.
fn tree(dir: &Path) -> BTreeMap<PathBuf, Vec<u8>> {
    let mut out = BTreeMap::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                out.insert(p.clone(), Vec::new());
                stack.push(p);
            } else {
                out.insert(p.clone(), std::fs::read(&p).unwrap());
            }
        }
    }
    out
}

fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for e in std::fs::read_dir(from).unwrap() {
        let e = e.unwrap();
        std::fs::copy(e.path(), to.join(e.file_name())).unwrap();
    }
}

fn sha256_hex(bytes: &[u8]) -> String {
    use sha2::Digest;
    sha2::Sha256::digest(bytes)
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect()
}

fn json(p: &Path) -> serde_json::Value {
    serde_json::from_slice(&std::fs::read(p).unwrap()).unwrap_or_else(|e| panic!("{p:?}: {e}"))
}

/// Checks `dir`'s manifest by hand: it lists every other file of the folder
/// with its size and SHA-256, and the identity of `summary.json`.
fn assert_manifest_verifies(dir: &Path) {
    let m = json(&dir.join("manifest.json"));
    let files = m["files"].as_object().expect("files");
    let mut on_disk: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n != "manifest.json")
        .collect();
    on_disk.sort();
    let listed: Vec<String> = files.keys().cloned().collect();
    assert_eq!(listed, on_disk, "{dir:?}: manifest lists every other file");
    for (name, want) in files {
        let bytes = std::fs::read(dir.join(name)).unwrap();
        assert_eq!(want["bytes"].as_u64(), Some(bytes.len() as u64), "{name}");
        assert_eq!(
            want["sha256"].as_str(),
            Some(sha256_hex(&bytes).as_str()),
            "{name}"
        );
    }
    let s = json(&dir.join("summary.json"));
    for k in [
        "campaign_sha256",
        "seed",
        "campaign_runs",
        "shard",
        "run_range",
    ] {
        assert_eq!(m[k], s[k], "{dir:?}: manifest {k}");
    }
    assert_eq!(
        m["campaign_sha256"].as_str(),
        Some(sha256_hex(&std::fs::read(dir.join("campaign.toml")).unwrap()).as_str())
    );
}

/// Byte offsets of the ASCII digits of `bytes` after the first line.
fn digit_offsets(bytes: &[u8]) -> Vec<usize> {
    let start = bytes.iter().position(|&b| b == b'\n').map_or(0, |p| p + 1);
    (start..bytes.len())
        .filter(|&k| bytes[k].is_ascii_digit())
        .collect()
}

fn three_shards(root: &Path) -> Vec<PathBuf> {
    (1..=3)
        .map(|k| {
            let d = root.join(format!("s{k}"));
            run_ok("tests/data/small.toml", &d, &["--shard", &format!("{k}/3")]);
            d
        })
        .collect()
}

#[test]
fn merge_refuses_a_shard_file_with_one_digit_altered() {
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path();
    let shards = three_shards(root);
    for s in &shards {
        assert_manifest_verifies(s);
    }
    let good = root.join("good");
    let o = merge(&shards, &good);
    assert_eq!(o.status.code(), Some(0), "{}", text(&o));
    assert_manifest_verifies(&good);
    // the merged folder is itself a verified campaign output (shard 1/1)
    let again = root.join("again");
    let o = merge(std::slice::from_ref(&good), &again);
    assert_eq!(o.status.code(), Some(0), "{}", text(&o));
    assert_manifest_verifies(&again);

    let victim = &shards[1];
    let before = tree(root);
    for file in ["runs.csv", "faults.csv", "summary.json", "campaign.toml"] {
        let original = std::fs::read(victim.join(file)).unwrap();
        let digits = digit_offsets(&original);
        assert!(digits.len() >= 3, "{file} has digits");
        // first, middle and last digit of the body, each moved by one
        for &k in &[
            digits[0],
            digits[digits.len() / 2],
            digits[digits.len() - 1],
        ] {
            let mut bytes = original.clone();
            bytes[k] = b'0' + (bytes[k] - b'0' + 1) % 10;
            std::fs::write(victim.join(file), &bytes).unwrap();
            let out = root.join("merged");
            let o = merge(&shards, &out);
            let err = String::from_utf8_lossy(&o.stderr);
            assert_eq!(o.status.code(), Some(2), "{file}@{k}: {}", text(&o));
            assert!(
                err.contains(&format!(
                    "{}: {file} does not match manifest.json",
                    victim.display()
                )),
                "{file}@{k}: {err}"
            );
            assert!(!out.exists(), "{file}@{k}: a merged folder was written");
            std::fs::write(victim.join(file), &original).unwrap();
        }
    }
    assert_eq!(
        tree(root),
        before,
        "a refused merge wrote or left something"
    );

    // a missing file, a missing manifest, a truncated file: refused too
    type Damage = fn(&Path);
    let cases: [(&str, Damage, &str); 4] = [
        (
            "faults.csv",
            |d| std::fs::remove_file(d.join("faults.csv")).unwrap(),
            "faults.csv is listed in manifest.json but missing",
        ),
        (
            "manifest.json",
            |d| std::fs::remove_file(d.join("manifest.json")).unwrap(),
            "no manifest.json",
        ),
        (
            "runs.csv",
            |d| {
                let b = std::fs::read(d.join("runs.csv")).unwrap();
                std::fs::write(d.join("runs.csv"), &b[..b.len() - 1]).unwrap();
            },
            "runs.csv does not match manifest.json",
        ),
        (
            "summary.json",
            |d| {
                let b = std::fs::read(d.join("summary.json")).unwrap();
                std::fs::write(d.join("summary.json"), [b.as_slice(), b"\n"].concat()).unwrap();
            },
            "summary.json does not match manifest.json",
        ),
    ];
    for (file, damage, needle) in cases {
        let saved = tree(victim);
        damage(victim);
        let out = root.join("merged");
        let o = merge(&shards, &out);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{file}: {}", text(&o));
        assert!(
            err.contains(&victim.display().to_string()) && err.contains(needle),
            "{file}: expected '{needle}' naming {victim:?}: {err}"
        );
        assert!(!out.exists(), "{file}: a merged folder was written");
        for f in std::fs::read_dir(victim).unwrap() {
            std::fs::remove_file(f.unwrap().path()).unwrap();
        }
        for (p, b) in saved {
            std::fs::write(p, b).unwrap();
        }
    }
    assert_eq!(tree(root), before);
}

#[test]
fn merge_refuses_an_out_folder_that_is_an_input_or_not_empty() {
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path();
    let shards = three_shards(root);
    let foreign = root.join("foreign");
    std::fs::create_dir(&foreign).unwrap();
    std::fs::write(foreign.join("notes.txt"), b"mine").unwrap();
    std::fs::write(root.join("a-file"), b"not a folder").unwrap();
    #[cfg(unix)]
    std::os::unix::fs::symlink(&shards[0], root.join("link-to-s1")).unwrap();
    let s1 = shards[0].to_str().unwrap().to_string();
    let mut cases: Vec<(PathBuf, &str)> = vec![
        (shards[0].clone(), "is the input shard"),
        (shards[2].clone(), "is the input shard"),
        (PathBuf::from(format!("{s1}/")), "is the input shard"),
        (PathBuf::from(format!("{s1}/../s1")), "is the input shard"),
        (shards[0].join("merged"), "is inside the input shard"),
        (root.to_path_buf(), "contains the input shard"),
        (foreign.clone(), "exists and is not an empty folder"),
        (
            root.join("a-file"),
            "a file exists there, expected a folder",
        ),
    ];
    #[cfg(unix)]
    cases.push((root.join("link-to-s1"), "is the input shard"));
    let before = tree(root);
    for (out, needle) in cases {
        let o = merge(&shards, &out);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "--out {out:?}: {}", text(&o));
        assert!(
            err.contains("--out") && err.contains(needle),
            "--out {out:?}: expected '{needle}': {err}"
        );
        assert_eq!(tree(root), before, "--out {out:?}: something was written");
    }
    // an existing empty folder is fine
    let empty = root.join("empty");
    std::fs::create_dir(&empty).unwrap();
    let o = merge(&shards, &empty);
    assert_eq!(o.status.code(), Some(0), "{}", text(&o));
    assert_manifest_verifies(&empty);
}

#[test]
fn resume_refuses_a_folder_that_is_not_a_partial_result_of_this_campaign() {
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path();
    let file = "tests/data/small.toml";
    let done = root.join("done");
    run_ok(file, &done, &["--shard", "1/3"]);
    let other = root.join("other");
    run_ok("tests/data/nofault.toml", &other, &["--shard", "1/3"]);
    let tampered = root.join("tampered");
    copy_dir(&done, &tampered);
    let mut b = std::fs::read(tampered.join("runs.csv")).unwrap();
    let k = *digit_offsets(&b).last().unwrap();
    b[k] = b'0' + (b[k] - b'0' + 1) % 10;
    std::fs::write(tampered.join("runs.csv"), b).unwrap();
    let foreign = root.join("foreign");
    std::fs::create_dir(&foreign).unwrap();
    std::fs::write(foreign.join("notes.txt"), b"mine").unwrap();
    let empty = root.join("empty");
    std::fs::create_dir(&empty).unwrap();
    // hidden staging folders that are not partial results of small.toml
    let staged_foreign = root.join("sf");
    std::fs::create_dir(root.join(".sf.partial")).unwrap();
    std::fs::write(root.join(".sf.partial").join("notes.txt"), b"mine").unwrap();
    let staged_other = root.join("so");
    std::fs::create_dir(root.join(".so.partial")).unwrap();
    std::fs::copy(
        "tests/data/nofault.toml",
        root.join(".so.partial").join("campaign.toml"),
    )
    .unwrap();
    let cases: Vec<(&Path, &str)> = vec![
        (&foreign, "is not a finished result of this campaign"),
        (&empty, "is not a finished result of this campaign"),
        (&tampered, "runs.csv does not match manifest.json"),
        (&other, "finished result of another campaign"),
        (
            &staged_foreign,
            "is not a partial result of this campaign file",
        ),
        (
            &staged_other,
            "is not a partial result of this campaign file",
        ),
    ];
    let before = tree(root);
    for (out, needle) in cases {
        let o = platoon(&run_args(file, out, &["--shard", "1/3", "--resume"]));
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{out:?}: {}", text(&o));
        assert!(err.contains(needle), "{out:?}: expected '{needle}': {err}");
        assert_eq!(tree(root), before, "{out:?}: something was written");
    }
    // the finished shard itself: nothing to do, nothing written
    let o = platoon(&run_args(file, &done, &["--shard", "1/3", "--resume"]));
    assert_eq!(o.status.code(), Some(0), "{}", text(&o));
    assert!(String::from_utf8_lossy(&o.stdout).contains("already complete"));
    assert_eq!(tree(root), before);
}

fn chunk_files(partial: &Path) -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(partial.join("chunks"))
        .map(|d| {
            d.map(|e| e.unwrap().path())
                .filter(|p| p.to_string_lossy().ends_with(".runs.csv"))
                .collect()
        })
        .unwrap_or_default();
    v.sort();
    v
}

fn wait_for(what: &str, child: &mut std::process::Child, mut ok: impl FnMut() -> bool) {
    let start = Instant::now();
    while !ok() {
        assert!(
            start.elapsed() < Duration::from_secs(120),
            "{what}: timed out"
        );
        assert!(
            child.try_wait().unwrap().is_none(),
            "{what}: the campaign finished first"
        );
        std::thread::sleep(Duration::from_millis(10));
    }
}

/// A campaign long enough to be caught mid-way: small.toml, 40 runs, one
/// run per chunk.
const LONG: [&str; 4] = ["--runs", "40", "--chunk", "1"];

#[cfg(unix)]
#[test]
fn a_second_process_on_the_same_out_is_refused_and_leaves_the_first_alone() {
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path();
    let out = root.join("busy");
    let partial = root.join(".busy.partial");
    let mut first = spawn_platoon(&run_args("tests/data/small.toml", &out, &LONG));
    wait_for("two chunks", &mut first, || {
        chunk_files(&partial).len() >= 2
    });
    let pid = first.id();
    for extra in [&[][..], &["--resume"][..]] {
        let mut args = LONG.to_vec();
        args.extend(extra);
        let chunks: Vec<(PathBuf, Vec<u8>)> = chunk_files(&partial)
            .into_iter()
            .map(|p| {
                let b = std::fs::read(&p).unwrap();
                (p, b)
            })
            .collect();
        let o = platoon(&run_args("tests/data/small.toml", &out, &args));
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{extra:?}: {}", text(&o));
        assert!(
            err.contains(&format!("in use by PID {pid}")),
            "{extra:?}: {err}"
        );
        for (p, b) in chunks {
            assert_eq!(
                std::fs::read(&p).ok().as_ref(),
                Some(&b),
                "{extra:?}: the first process's chunk {p:?} was touched"
            );
        }
    }
    sigint(&first);
    let (code, err) = wait_exit(&mut first);
    assert_eq!(code, Some(130), "{err}");
    // the lock went with the first process: the second may now resume
    let o = platoon(&run_args(
        "tests/data/small.toml",
        &out,
        &[&LONG[..], &["--resume"]].concat(),
    ));
    assert_eq!(o.status.code(), Some(0), "{}", text(&o));
    assert_manifest_verifies(&out);
}

#[cfg(unix)]
#[test]
fn ctrl_c_exits_130_keeps_chunks_and_resume_gives_the_same_bytes_and_its_own_rate() {
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path();
    let whole = root.join("whole");
    run_ok("tests/data/small.toml", &whole, &LONG);
    let out = root.join("int");
    let partial = root.join(".int.partial");
    let mut child = spawn_platoon(&run_args("tests/data/small.toml", &out, &LONG));
    // most of the runs done, so that a rate over all runs would be far off
    wait_for("30 chunks", &mut child, || {
        chunk_files(&partial).len() >= 30
    });
    sigint(&child);
    let (code, err) = wait_exit(&mut child);
    assert_eq!(code, Some(130), "{err}");
    assert!(
        err.contains("interrupted") && err.contains("--resume"),
        "{err}"
    );
    assert!(!out.exists());
    let kept = chunk_files(&partial).len();
    assert!((30..40).contains(&kept), "{kept} chunks kept");
    assert!(
        !partial.join(".lock").exists(),
        "the PID file outlived the process"
    );
    let o = platoon(&run_args(
        "tests/data/small.toml",
        &out,
        &[&LONG[..], &["--resume"]].concat(),
    ));
    assert_eq!(o.status.code(), Some(0), "{}", text(&o));
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(stdout.contains(&format!("resumed {kept} runs")), "{stdout}");
    for f in ["runs.csv", "faults.csv"] {
        assert_eq!(
            std::fs::read(out.join(f)).unwrap(),
            std::fs::read(whole.join(f)).unwrap(),
            "{f}"
        );
    }
    let figures = |p: &Path| {
        let mut v = json(&p.join("summary.json"));
        v.as_object_mut().unwrap().remove("seconds");
        v
    };
    assert_eq!(figures(&out), figures(&whole));
    assert_manifest_verifies(&out);
    assert!(!partial.exists());

    // "... 40 runs x 3 policies in S s (R runs/s) ...": R counts the runs
    // this process computed, 40 - kept, not the 40
    let line = stdout.lines().next().unwrap();
    let num = |after: &str, before: &str| -> f64 {
        let s = &line[line.find(after).unwrap() + after.len()..];
        s[..s.find(before).unwrap()].trim().parse().unwrap()
    };
    let rate = num("(", " runs/s");
    let seconds = json(&out.join("summary.json"))["seconds"].as_f64().unwrap();
    let computed = (40 - kept) as f64;
    let expected = computed / seconds;
    assert!(
        (rate - expected).abs() <= 0.05 + 1e-3 * expected,
        "rate {rate} runs/s, expected {expected} ({computed} runs in {seconds} s): {line}"
    );
    let stderr = String::from_utf8_lossy(&o.stderr);
    let progress = stderr
        .lines()
        .rfind(|l| l.starts_with("progress: 40/40 runs"))
        .unwrap_or_else(|| panic!("{stderr}"));
    let p: f64 = progress
        .split(", ")
        .nth(1)
        .and_then(|s| s.strip_suffix(" runs/s"))
        .unwrap()
        .parse()
        .unwrap();
    // the progress clock differs a little from the campaign's (it stops
    // before the final concatenation); a rate over all 40 runs would be at
    // least 40 / 10 = 4 times the expected one
    assert!(
        p <= expected * 2.0 + 0.05 && p >= expected * 0.3,
        "progress rate {p}, expected about {expected}: {progress}"
    );
}

#[test]
fn report_html_escapes_the_campaign_description() {
    // (a campaign name may hold only ASCII letters, digits, `_`, `-` and `.`:
    // nothing HTML would read, and `<` is refused, tests/it/bad_input.rs; the
    // report escapes it all the same)
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("evil.toml");
    std::fs::write(
        &file,
        r#"[campaign]
name = "evil.name"
description = "</p><h1>big</h1><script>alert('d')</script> & \"quoted\""
runs = 2
seed = 1
duration_s = 3.0
policies = ["paper", "none"]

[faults]
per_platoon = [1, 1]
onset_s = [1.0, 2.0]

[faults.components]
k = 1.0

[faults.magnitude]
k = [0.2, 0.6]
"#,
    )
    .unwrap();
    let out = dir.path().join("r");
    run_ok(file.to_str().unwrap(), &out, &[]);
    let html = std::fs::read_to_string(out.join("report.html")).unwrap();
    for raw in [
        "<script",
        "</script>",
        "</p><h1>",
        "<h1>big",
        "alert('d')",
        "\"quoted\"",
    ] {
        assert!(
            !html.contains(raw),
            "report.html contains {raw:?} unescaped"
        );
    }
    let escaped = "&lt;/p&gt;&lt;h1&gt;big&lt;/h1&gt;&lt;script&gt;alert(&#39;d&#39;)&lt;/script&gt; &amp; &quot;quoted&quot;";
    assert!(html.contains(escaped), "report.html lacks {escaped:?}");
    assert_eq!(html.matches("<h1>").count(), 1, "one heading: the title");
    assert_eq!(
        json(&out.join("summary.json"))["campaign"].as_str(),
        Some("evil.name")
    );
    assert_manifest_verifies(&out);
}

#[test]
fn devices_json_lists_the_cpu_and_auto_never_takes_a_software_adapter() {
    let o = platoon(&["devices", "--json"]);
    assert_eq!(o.status.code(), Some(0), "{}", text(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let list = v.as_array().expect("an array");
    let cpus: Vec<_> = list.iter().filter(|d| d["kind"] == "cpu").collect();
    assert_eq!(cpus.len(), 1, "{v}");
    assert!(cpus[0]["threads"].as_u64().unwrap() >= 1, "{v}");
    let text_out = String::from_utf8_lossy(&platoon(&["devices"]).stdout).into_owned();
    assert!(text_out.contains("cpu: "), "{text_out}");
    let gpus: Vec<_> = list.iter().filter(|d| d["kind"] == "gpu").collect();
    for d in &gpus {
        let name = d["name"].as_str().unwrap().to_lowercase();
        if d["device_type"] == "Cpu" || name.contains("llvmpipe") || name.contains("lavapipe") {
            assert_eq!(d["hardware"], false, "{d}");
        }
    }
    if common::ci() {
        assert!(!gpus.is_empty(), "CI is set but no adapter is listed: {v}");
    }
    if gpus.iter().all(|d| d["hardware"] == false) {
        // only software adapters (or none): auto runs on the CPU
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("auto");
        let o = platoon(&[
            "campaign",
            "run",
            "tests/data/nofault.toml",
            "--backend",
            "auto",
            "--runs",
            "1",
            "--out",
            out.to_str().unwrap(),
        ]);
        assert_eq!(o.status.code(), Some(0), "{}", text(&o));
        assert_eq!(
            json(&out.join("summary.json"))["backend"]["kind"],
            "cpu",
            "auto took a software adapter: {}",
            text(&o)
        );
    }
}

#[test]
fn scenario_refuses_an_out_folder_with_files_before_running() {
    let dir = tempfile::tempdir().unwrap();
    let foreign = dir.path().join("foreign");
    std::fs::create_dir(&foreign).unwrap();
    std::fs::write(foreign.join("summary.json"), b"{\"mine\": true}").unwrap();
    let before = tree(dir.path());
    let o = platoon(&[
        "scenario",
        "normal",
        "--duration",
        "1",
        "--no-plots",
        "--out",
        foreign.to_str().unwrap(),
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    assert!(
        err.contains("--out") && err.contains("not an empty folder"),
        "{err}"
    );
    assert_eq!(tree(dir.path()), before);
    // an empty folder receives the results
    let empty = dir.path().join("empty");
    std::fs::create_dir(&empty).unwrap();
    let o = platoon(&[
        "scenario",
        "normal",
        "--duration",
        "1",
        "--no-plots",
        "--out",
        empty.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", text(&o));
    assert!(empty.join("summary.json").is_file());
}
