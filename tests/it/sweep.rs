//! `[sweep]` campaigns: points.csv, the `point` column, pairing on common
//! random numbers, grid and zip order, bad sweeps (exit 2, located, nothing
//! written), resume, shards and merge, replay of a point's run, and a sweep
//! of equal points that reproduces the plain campaign's rows bit for bit.

use crate::common::{kill_after_chunks, platoon, platoon_in, tree};
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

/// A small campaign without a `[sweep]` (noise on, so that the sensor
/// noise and the thresholds both travel as per-lane settings).
const PLAIN: &str = r#"[campaign]
name = "sweep"
runs = 6
seed = 3
duration_s = 5.0
policies = ["paper", "none"]

[faults]
per_platoon = [1, 2]
onset_s = [1.0, 3.0]

[faults.components]
U_m = 1.0
k = 1.0
"D_f:w" = 1.0
tau = 1.0

[faults.magnitude]
U_m = [0.3, 0.8]
k = [0.2, 0.6]
"D_f:w" = [0.5, 2.0]
tau = [1.0, 4.0]

[noise]
current_std_a = 0.001
speed_std_rad_s = 0.0005

[fdi]
r1 = 1.0
"#;

fn with_sweep(body: &str) -> String {
    format!("{PLAIN}\n[sweep]\n{body}")
}

fn ok(o: &std::process::Output) -> String {
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}\n{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    String::from_utf8_lossy(&o.stdout).into_owned()
}

fn run(file: &Path, out: &Path, extra: &[&str]) -> String {
    run_on("cpu", file, out, extra)
}

fn run_on(backend: &str, file: &Path, out: &Path, extra: &[&str]) -> String {
    let mut args = vec![
        "campaign",
        "run",
        file.to_str().unwrap(),
        "--backend",
        backend,
        "--out",
        out.to_str().unwrap(),
    ];
    args.extend_from_slice(extra);
    ok(&platoon(&args))
}

fn read(p: &Path) -> String {
    String::from_utf8(std::fs::read(p).unwrap()).unwrap()
}

/// A CSV file as its header and records.
fn csv_of(p: &Path) -> (Vec<String>, Vec<Vec<String>>) {
    let mut r = csv::Reader::from_path(p).unwrap();
    let h = r.headers().unwrap().iter().map(String::from).collect();
    let rows = r
        .records()
        .map(|x| x.unwrap().iter().map(String::from).collect())
        .collect();
    (h, rows)
}

/// The rows of `point` with the point column taken off.
fn point_rows(rows: &[Vec<String>], point: usize) -> Vec<Vec<String>> {
    rows.iter()
        .filter(|r| r[0] == point.to_string())
        .map(|r| r[1..].to_vec())
        .collect()
}

fn figures(p: &Path) -> serde_json::Value {
    let mut v: serde_json::Value = serde_json::from_str(&read(&p.join("summary.json"))).unwrap();
    for k in ["seconds", "backend"] {
        v.as_object_mut().unwrap().remove(k);
    }
    v
}

/// The three-point sweep over `fdi.r1` and `fdi.r2`, run once for the tests
/// that read it.
fn whole() -> &'static (PathBuf, PathBuf) {
    static WHOLE: OnceLock<(PathBuf, PathBuf)> = OnceLock::new();
    WHOLE.get_or_init(|| {
        let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("sweep-whole");
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let file = dir.join("sweep.toml");
        // zip: the last point's thresholds are out of reach of any residual
        std::fs::write(
            &file,
            with_sweep(
                "mode = \"zip\"\n\"fdi.r1\" = [0.5, 1.0, 1e6]\n\"fdi.r2\" = [0.5, 0.5, 1e6]\n",
            ),
        )
        .unwrap();
        let out = dir.join("whole");
        run(&file, &out, &[]);
        (file, out)
    })
}

#[test]
fn a_sweep_writes_its_points_and_pairs_their_runs() {
    let (_, out) = whole();
    assert_eq!(
        read(&out.join("points.csv")),
        "point,fdi.r1,fdi.r2\n0,0.5,0.5\n1,1,0.5\n2,1000000,1000000\n"
    );
    let (h, rows) = csv_of(&out.join("runs.csv"));
    assert_eq!(&h[..3], ["point", "run", "policy"]);
    assert_eq!(rows.len(), 6 * 3 * 2);
    // run, then point, then policy
    let order: Vec<(String, String, String)> = rows
        .iter()
        .map(|r| (r[1].clone(), r[0].clone(), r[2].clone()))
        .collect();
    let mut want = Vec::new();
    for run in 0..6 {
        for point in 0..3 {
            for pol in ["paper", "none"] {
                want.push((run.to_string(), point.to_string(), pol.to_string()));
            }
        }
    }
    assert_eq!(order, want);
    // common random numbers: the same faults at every point
    let (fh, faults) = csv_of(&out.join("faults.csv"));
    assert_eq!(&fh[..2], ["point", "run"]);
    let f0 = point_rows(&faults, 0);
    assert!(!f0.is_empty());
    for p in 1..3 {
        assert_eq!(point_rows(&faults, p), f0, "faults of point {p}");
    }
    // the three points share one launch, each lane with its thresholds:
    // the low ones detect faults, the unreachable ones none
    let detected = |p: usize| -> u64 {
        point_rows(&rows, p)
            .iter()
            .map(|r| r[8].parse::<u64>().unwrap())
            .sum()
    };
    assert!(detected(0) > 0, "no fault detected at point 0");
    assert_eq!(detected(2), 0, "thresholds of 1e6 detected a fault");
    let (sh, srows) = csv_of(&out.join("summary.csv"));
    assert_eq!(sh[..2], ["point", "policy"]);
    assert!(["0", "1", "2"]
        .iter()
        .all(|p| srows.iter().any(|r| &r[0] == p)));
    let s: serde_json::Value = serde_json::from_str(&read(&out.join("summary.json"))).unwrap();
    assert!(
        s.get("policies").is_none(),
        "a sweep's figures are per point"
    );
    assert_eq!(s["sweep"]["keys"], serde_json::json!(["fdi.r1", "fdi.r2"]));
    let points = s["points"].as_array().unwrap();
    assert_eq!(points.len(), 3);
    assert_eq!(s["sweep"]["mode"], "zip");
    for (k, r1) in [0.5, 1.0, 1e6].into_iter().enumerate() {
        assert_eq!(points[k]["point"], k);
        assert_eq!(points[k]["values"]["fdi.r1"], r1);
        assert_eq!(points[k]["policies"]["paper"]["runs"], 6);
        assert!(points[k]["policies"]["none"]["success"]["rate"].is_number());
    }
    let svg = read(&out.join("sweep.svg"));
    assert!(
        svg.starts_with("<svg") && svg.contains("Success rate"),
        "sweep.svg"
    );
    let html = read(&out.join("report.html"));
    assert!(html.contains("<h2>Sweep</h2>"));
    assert!(html.contains("Mean progress ratio"), "sweep.svg is inline");
    let manifest: serde_json::Value =
        serde_json::from_str(&read(&out.join("manifest.json"))).unwrap();
    assert!(manifest["files"]["points.csv"].is_object());
}

#[test]
fn replay_takes_the_point_of_a_sweep() {
    let (_, whole) = whole();
    let dir = tempfile::tempdir().unwrap();
    let w = whole.to_str().unwrap();
    let out = dir.path().join("replayed");
    for (point, run) in [("0", "1"), ("2", "4")] {
        let o = dir.path().join(format!("p{point}"));
        let stdout = ok(&platoon(&[
            "campaign",
            "replay",
            w,
            "--run",
            run,
            "--point",
            point,
            "--policy",
            "paper",
            "--out",
            o.to_str().unwrap(),
        ]));
        assert!(stdout.contains("equals the stored row"), "{stdout}");
        let s: serde_json::Value = serde_json::from_str(&read(&o.join("summary.json"))).unwrap();
        assert_eq!(s["replay"]["point"].to_string(), point);
    }
    // a sweep needs --point, in range
    for (args, needle) in [
        (vec!["--run", "1"], "--point"),
        (vec!["--run", "1", "--point", "3"], "--point 3"),
    ] {
        let mut a = vec!["campaign", "replay", w];
        a.extend(args);
        a.extend(["--out", out.to_str().unwrap()]);
        let o = platoon(&a);
        let e = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{a:?}: {e}");
        assert!(e.contains(needle), "{a:?}: {e}");
        assert!(!out.exists());
    }
    // the report's replay commands name the point
    let html = read(&whole.join("report.html"));
    if html.contains("campaign replay") {
        assert!(html.contains("--point "), "replay commands without --point");
    }
}

#[test]
fn replay_refuses_a_point_of_a_plain_campaign() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("plain.toml");
    std::fs::write(&file, PLAIN.replace("runs = 6", "runs = 1")).unwrap();
    let w = dir.path().join("plain");
    run(&file, &w, &[]);
    let out = dir.path().join("r");
    let o = platoon(&[
        "campaign",
        "replay",
        w.to_str().unwrap(),
        "--run",
        "0",
        "--point",
        "0",
        "--out",
        out.to_str().unwrap(),
    ]);
    let e = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{e}");
    assert!(e.contains("--point 0") && e.contains("no [sweep]"), "{e}");
    assert!(!out.exists());
}

#[test]
fn sweep_shards_merge_and_resume_to_the_whole() {
    let (file, whole) = whole();
    let dir = tempfile::tempdir().unwrap();
    let mut shards = Vec::new();
    for k in 1..=3 {
        let d = dir.path().join(format!("s{k}"));
        run(file, &d, &["--shard", &format!("{k}/3")]);
        shards.push(d);
    }
    let merged = dir.path().join("merged");
    let mut args = vec!["campaign", "merge"];
    args.extend(shards.iter().map(|d| d.to_str().unwrap()));
    args.extend(["--out", merged.to_str().unwrap()]);
    let m = platoon(&args);
    ok(&m);
    // the merge says every point, as `campaign run` does
    let said = String::from_utf8_lossy(&m.stdout);
    let points = std::fs::read_to_string(whole.join("points.csv"))
        .unwrap()
        .lines()
        .count()
        - 1;
    assert!(said.contains(&format!(" x {points} points")), "{said}");
    for k in 0..points {
        assert!(said.contains(&format!("  point {k}: ")), "{said}");
    }
    for f in ["runs.csv", "faults.csv", "summary.csv", "points.csv"] {
        assert_eq!(read(&merged.join(f)), read(&whole.join(f)), "merged {f}");
    }
    assert_eq!(figures(&merged), figures(whole));

    let killed = dir.path().join("killed");
    let args = [
        "campaign",
        "run",
        file.to_str().unwrap(),
        "--backend",
        "cpu",
        "--chunk",
        "1",
        "--out",
        killed.to_str().unwrap(),
    ];
    let done = kill_after_chunks(&args, &killed, 2);
    assert!((2..6).contains(&done), "{done} chunks");
    let mut resume = args.to_vec();
    resume.push("--resume");
    let stdout = ok(&platoon(&resume));
    assert!(stdout.contains(&format!("resumed {done} runs")), "{stdout}");
    for f in ["runs.csv", "faults.csv", "summary.csv", "points.csv"] {
        assert_eq!(read(&killed.join(f)), read(&whole.join(f)), "resumed {f}");
    }
    assert_eq!(figures(&killed), figures(whole));
}

#[test]
fn equal_points_reproduce_the_plain_campaign_bit_for_bit_on_the_gpu() {
    // as below on the GPU backend, both mappings: points 1 and 2 share the
    // launch of point 0 (unreachable thresholds, no noise) with their
    // thresholds and noise in their lanes' inputs; their rows are the plain
    // GPU campaign's, byte for byte, and point 0 detects nothing
    let dir = tempfile::tempdir().unwrap();
    let plain = dir.path().join("plain.toml");
    let swept = dir.path().join("swept.toml");
    std::fs::write(&plain, PLAIN).unwrap();
    std::fs::write(
        &swept,
        with_sweep(
            "mode = \"zip\"\n\"fdi.r1\" = [1e6, 1.0, 1.0]\n\"fdi.r2\" = [1e6, 0.5, 0.5]\n\"noise.current_std_a\" = [0.0, 0.001, 0.001]\n",
        ),
    )
    .unwrap();
    if crate::common::adapter_or_skip("equal points on the GPU", || {
        platoon::engine::gpu_backend::GpuBackend::new(false)
    })
    .is_none()
    {
        return;
    }
    for mapping in ["lane", "vehicle"] {
        let (p, s) = (
            dir.path().join(format!("p-{mapping}")),
            dir.path().join(format!("s-{mapping}")),
        );
        run_on("gpu", &plain, &p, &["--gpu-mapping", mapping]);
        run_on("gpu", &swept, &s, &["--gpu-mapping", mapping]);
        let (_, prow) = csv_of(&p.join("runs.csv"));
        let (_, srow) = csv_of(&s.join("runs.csv"));
        assert!(prow.iter().any(|r| r[8] != "0"), "no fault detected");
        for k in 1..3 {
            assert_eq!(
                point_rows(&srow, k),
                prow,
                "{mapping}: runs.csv of point {k}"
            );
        }
        assert_ne!(
            point_rows(&srow, 0),
            prow,
            "{mapping}: point 0 is another campaign"
        );
    }
}

#[test]
fn equal_points_reproduce_the_plain_campaign_bit_for_bit() {
    // points 1 and 2 are the file's own settings; all three share one
    // launch under the batch configuration of point 0 (other thresholds, no
    // noise), points 1 and 2 with their thresholds and noise as per-lane
    // settings: their rows must be the plain campaign's, byte for byte
    let dir = tempfile::tempdir().unwrap();
    let plain = dir.path().join("plain.toml");
    let swept = dir.path().join("swept.toml");
    std::fs::write(&plain, PLAIN).unwrap();
    std::fs::write(
        &swept,
        with_sweep(
            "mode = \"zip\"\n\"fdi.r1\" = [2.0, 1.0, 1.0]\n\"noise.current_std_a\" = [0.0, 0.001, 0.001]\n",
        ),
    )
    .unwrap();
    let (p, s) = (dir.path().join("p"), dir.path().join("s"));
    run(&plain, &p, &[]);
    run(&swept, &s, &[]);
    let (ph, prow) = csv_of(&p.join("runs.csv"));
    let (sh, srow) = csv_of(&s.join("runs.csv"));
    assert_eq!(sh[1..], ph[..]);
    let (_, pf) = csv_of(&p.join("faults.csv"));
    let (_, sf) = csv_of(&s.join("faults.csv"));
    for k in 1..3 {
        assert_eq!(point_rows(&srow, k), prow, "runs.csv of point {k}");
        assert_eq!(point_rows(&sf, k), pf, "faults.csv of point {k}");
    }
    assert_eq!(point_rows(&sf, 0), pf, "faults.csv of point 0 (paired)");
    let plain_summary = figures(&p);
    let sweep_summary = figures(&s);
    for k in 1..3 {
        assert_eq!(
            sweep_summary["points"][k]["policies"], plain_summary["policies"],
            "summary of point {k}"
        );
    }
    // and a plain campaign has no point column, no points.csv, no sweep.svg
    assert_eq!(ph[0], "run");
    assert!(!p.join("points.csv").exists() && !p.join("sweep.svg").exists());
    assert!(plain_summary.get("points").is_none());
}

#[test]
fn grid_and_zip_count_and_order_their_points() {
    let dir = tempfile::tempdir().unwrap();
    let grid = dir.path().join("grid.toml");
    let text = with_sweep("\"fdi.debounce\" = [1, 2]\n\"vehicle.mass\" = [300.0, 350.0, 400.0]\n")
        .replace("runs = 6", "runs = 1")
        .replace("duration_s = 5.0", "duration_s = 3.0")
        .replace("onset_s = [1.0, 3.0]", "onset_s = [1.0, 2.0]");
    std::fs::write(&grid, &text).unwrap();
    let zip = dir.path().join("zip.toml");
    std::fs::write(
        &zip,
        text.replace("[sweep]\n", "[sweep]\nmode = \"zip\"\n")
            .replace("[300.0, 350.0, 400.0]", "[300.0, 350.0]"),
    )
    .unwrap();
    for (file, points, lanes) in [(&grid, 6, 18), (&zip, 2, 6)] {
        let stdout = ok(&platoon(&[
            "campaign",
            "validate",
            file.to_str().unwrap(),
            "--backend",
            "cpu",
            "--calibrate-s",
            "0.01",
        ]));
        assert!(stdout.contains(&format!("points   {points} (")), "{stdout}");
        assert!(stdout.contains(&format!("lanes    {lanes} (")), "{stdout}");
    }
    let out = dir.path().join("g");
    run(&grid, &out, &[]);
    assert_eq!(
        read(&out.join("points.csv")),
        "point,fdi.debounce,vehicle.mass\n0,1,300\n1,1,350\n2,1,400\n3,2,300\n4,2,350\n5,2,400\n"
    );
    // a 2-D grid: a heat map per policy, the values printed in the cells
    let svg = read(&out.join("sweep.svg"));
    assert!(svg.contains("Success rate, paper") && svg.contains("Success rate, none"));
    let (_, rows) = csv_of(&out.join("runs.csv"));
    assert_eq!(rows.len(), 6 * 2);
}

/// 1-based line and column just after `prefix` in `text`.
fn after(text: &str, prefix: &str) -> String {
    let at = text.find(prefix).unwrap_or_else(|| panic!("{prefix}")) + prefix.len();
    let line = text[..at].matches('\n').count() + 1;
    let col = at - text[..at].rfind('\n').map_or(0, |p| p + 1) + 1;
    format!("{line}:{col}")
}

#[test]
fn bad_sweeps_exit_2_located_and_write_nothing() {
    // (the [sweep] body, where the error points (the text before it), a word of the message)
    let cases: &[(&str, &str, &str)] = &[
        ("\"fdi.r9\" = [1.0]\n", "\"fdi.r9\" = ", "unknown sweep key"),
        (
            "\"nothing\" = [1.0]\n",
            "\"nothing\" = ",
            "unknown sweep key",
        ),
        (
            "\"campaign.runs\" = [1, 2]\n",
            "\"campaign.runs\" = ",
            "cannot be swept",
        ),
        (
            "\"campaign.seed\" = [1]\n",
            "\"campaign.seed\" = ",
            "cannot be swept",
        ),
        (
            "\"campaign.name\" = [1]\n",
            "\"campaign.name\" = ",
            "cannot be swept",
        ),
        (
            "\"campaign.policies\" = [1]\n",
            "\"campaign.policies\" = ",
            "cannot be swept",
        ),
        (
            "\"lead.profile\" = [1]\n",
            "\"lead.profile\" = ",
            "cannot be swept",
        ),
        (
            "\"faults.wheels\" = [1]\n",
            "\"faults.wheels\" = ",
            "cannot be swept",
        ),
        (
            "\"vehicle.nope\" = [1]\n",
            "\"vehicle.nope\" = ",
            "has no key",
        ),
        (
            "\"platoon.initial_gaps\" = [1]\n",
            "\"platoon.initial_gaps\" = ",
            "only numbers",
        ),
        (
            "\"faults.magnitude.X\" = [[0.1, 0.2]]\n",
            "\"faults.magnitude.X\" = ",
            "unknown component",
        ),
        ("\"fdi.r1\" = []\n", "\"fdi.r1\" = ", "is empty"),
        ("\"fdi.r1\" = 1.0\n", "\"fdi.r1\" = ", "expected a list"),
        (
            "\"fdi.r1\" = [\"a\"]\n",
            "\"fdi.r1\" = ",
            "expected a finite number",
        ),
        (
            "\"fdi.debounce\" = [1.5]\n",
            "\"fdi.debounce\" = ",
            "expected an integer",
        ),
        (
            "\"faults.onset_s\" = [1.0]\n",
            "\"faults.onset_s\" = ",
            "expected a pair",
        ),
        (
            "\"faults.onset_s\" = [[1.0, 2.0, 3.0]]\n",
            "\"faults.onset_s\" = ",
            "expected a pair",
        ),
        (
            "mode = \"zip\"\n\"fdi.r1\" = [1, 2]\n\"fdi.r2\" = [1]\n",
            "\"fdi.r2\" = ",
            "mode = \"zip\"",
        ),
        (
            "mode = \"spiral\"\n\"fdi.r1\" = [1]\n",
            "mode = ",
            "sweep.mode",
        ),
        ("mode = \"zip\"\n", "[sweep]", "names no key"),
        (
            "\"fdi.r1\" = [0.5, -1.0]\n",
            "\"fdi.r1\" = ",
            "sweep point 1 (fdi.r1 = -1)",
        ),
        (
            "\"fdi.r2\" = [1.0]\n\"fdi.r1\" = [0.5, 0.0]\n",
            "\"fdi.r1\" = ",
            "must be a positive",
        ),
        (
            "\"faults.onset_s\" = [[1.0, 99.0]]\n",
            "\"faults.onset_s\" = ",
            "sweep point 0",
        ),
        (
            "\"fdi.debounce\" = [0]\n",
            "\"fdi.debounce\" = ",
            "at least 1 sample",
        ),
        (
            "\"noise.current_std_a\" = [-0.1]\n",
            "\"noise.current_std_a\" = ",
            "non-negative",
        ),
        (
            "\"platoon.vehicles\" = [0]\n",
            "\"platoon.vehicles\" = ",
            "sweep point 0",
        ),
        (
            "\"campaign.duration_s\" = [5.0, 0.0]\n",
            "\"campaign.duration_s\" = ",
            "sweep point 1",
        ),
        (
            "\"mission.min_progress\" = [2.0]\n",
            "\"mission.min_progress\" = ",
            "must not exceed",
        ),
    ];
    let dir = tempfile::tempdir().unwrap();
    for (body, at, needle) in cases {
        let text = with_sweep(body);
        // the value list's first character; the header's for a sweep of no key
        let at = if *at == "[sweep]" {
            let line = text[..text.find("\n[sweep]").unwrap()]
                .matches('\n')
                .count()
                + 2;
            format!("{line}:1")
        } else {
            after(&text, &format!("\n{at}"))
        };
        std::fs::write(dir.path().join("bad.toml"), &text).unwrap();
        let before = tree(dir.path());
        let run = [
            "campaign",
            "run",
            "bad.toml",
            "--backend",
            "cpu",
            "--out",
            "out",
        ];
        let validate = ["campaign", "validate", "bad.toml", "--backend", "cpu"];
        for args in [&run[..], &validate[..]] {
            let o = platoon_in(dir.path(), args, &[], None);
            let e = String::from_utf8_lossy(&o.stderr);
            assert_eq!(o.status.code(), Some(2), "{body}: {e}");
            assert!(
                e.contains(&format!("bad.toml:{at}:")),
                "{body}: expected bad.toml:{at}: in {e}"
            );
            assert!(e.contains(needle), "{body}: expected {needle:?} in {e}");
            assert!(!e.contains("panicked"), "{e}");
            assert_eq!(tree(dir.path()), before, "{body}: wrote something");
        }
    }
    // calibrate takes a plain campaign only
    std::fs::write(
        dir.path().join("bad.toml"),
        with_sweep("\"fdi.r1\" = [1.0]\n"),
    )
    .unwrap();
    let before = tree(dir.path());
    let o = platoon_in(
        dir.path(),
        &[
            "campaign",
            "calibrate",
            "bad.toml",
            "--false-alarm-rate",
            "0.01",
        ],
        &[],
        None,
    );
    let e = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{e}");
    assert!(e.contains("[sweep]"), "{e}");
    assert_eq!(tree(dir.path()), before);
}

#[test]
fn a_threshold_sweep_on_the_gpu_agrees_with_the_cpu() {
    // the GPU kernel takes thresholds and noise per lane: the points share
    // a launch, and the rows agree with the CPU's within parity (here the
    // outcome and the detections, field for field)
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("g.toml");
    let text = with_sweep("mode = \"zip\"\n\"fdi.r1\" = [1.0, 1e6]\n\"fdi.r2\" = [0.5, 1e6]\n")
        .replace("runs = 6", "runs = 2")
        .replace("duration_s = 5.0", "duration_s = 2.0")
        .replace("onset_s = [1.0, 3.0]", "onset_s = [0.5, 1.0]");
    std::fs::write(&file, text).unwrap();
    let (g, c) = (dir.path().join("gpu"), dir.path().join("cpu"));
    let f = file.to_str().unwrap();
    let o = platoon(&[
        "campaign",
        "run",
        f,
        "--backend",
        "gpu",
        "-q",
        "--out",
        g.to_str().unwrap(),
    ]);
    if crate::common::adapter_or_skip("sweep on the GPU", || {
        if o.status.success() {
            Ok(())
        } else {
            Err(String::from_utf8_lossy(&o.stderr).into_owned())
        }
    })
    .is_none()
    {
        return;
    }
    run(&file, &c, &[]);
    let cols = |d: &Path| -> Vec<Vec<String>> {
        let (h, rows) = csv_of(&d.join("runs.csv"));
        let at = |name: &str| h.iter().position(|c| c == name).unwrap();
        let keep = [
            at("point"),
            at("run"),
            at("policy"),
            at("outcome"),
            at("faults_detected"),
        ];
        rows.iter()
            .map(|r| keep.iter().map(|&k| r[k].clone()).collect())
            .collect()
    };
    assert_eq!(cols(&g), cols(&c));
    let detected: u64 = cols(&g)
        .iter()
        .filter(|r| r[0] == "1")
        .map(|r| r[4].parse::<u64>().unwrap())
        .sum();
    assert_eq!(
        detected, 0,
        "the unreachable thresholds of point 1 detected a fault"
    );
    assert_eq!(read(&g.join("points.csv")), read(&c.join("points.csv")));
}
