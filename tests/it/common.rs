//! Helpers shared by the integration tests.
#![allow(dead_code)]

use platoon::campaign::CampaignSpec;
use platoon::engine::{Lane, LaneMetrics, RunDraw};
use platoon::faults::{Component, Fault, Profile, SensorMode};
use platoon::sim::{run_scenario, ScenarioName, ScenarioResult, ScenarioSpec};
use std::collections::BTreeMap;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};

/// The environment variables that select a shard: removed for every run of
/// the binary, so that a test run inside a Slurm or Kubernetes job is not
/// taken for a shard.
const SHARD_ENV: [&str; 5] = [
    "SLURM_ARRAY_TASK_ID",
    "SLURM_ARRAY_TASK_COUNT",
    "SLURM_ARRAY_TASK_MIN",
    "SLURM_ARRAY_TASK_MAX",
    "JOB_COMPLETION_INDEX",
];

/// The binary with `args`, the sharding environment removed.
fn command<S: AsRef<std::ffi::OsStr>>(args: &[S]) -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_platoon"));
    for k in SHARD_ENV {
        c.env_remove(k);
    }
    c.args(args);
    c
}

/// Runs the `platoon` binary with `args`; its exit status and output.
pub fn platoon<S: AsRef<std::ffi::OsStr>>(args: &[S]) -> Output {
    command(args).output().expect("the binary runs")
}

/// Starts the binary with `args` in the background: stdout discarded,
/// stderr piped (for [`wait_exit`]).
pub fn spawn_platoon<S: AsRef<std::ffi::OsStr>>(args: &[S]) -> std::process::Child {
    command(args)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("the binary starts")
}

/// `campaign run FILE --backend cpu --out OUT`, then `extra`.
pub fn run_args(file: &str, out: &Path, extra: &[&str]) -> Vec<String> {
    let mut v: Vec<String> = ["campaign", "run", file, "--backend", "cpu", "--out"]
        .iter()
        .map(|s| s.to_string())
        .collect();
    v.push(out.to_str().unwrap().to_string());
    v.extend(extra.iter().map(|s| s.to_string()));
    v
}

/// Runs the binary in `cwd` with `env` added (the sharding environment
/// removed) and `stdin` on its standard input (none when `None`).
pub fn platoon_in(cwd: &Path, args: &[&str], env: &[(&str, &str)], stdin: Option<&[u8]>) -> Output {
    let mut c = command(args);
    c.current_dir(cwd)
        .envs(env.iter().copied())
        .stdin(if stdin.is_some() {
            Stdio::piped()
        } else {
            Stdio::null()
        })
        .stdout(Stdio::piped())
        .stderr(Stdio::piped());
    let mut child = c.spawn().expect("the binary runs");
    if let Some(bytes) = stdin {
        // the child may refuse before reading everything: a broken pipe is fine
        let _ = child.stdin.take().unwrap().write_all(bytes);
    }
    child.wait_with_output().expect("the binary runs")
}

/// A CSV file's records: header names to fields, in file order.
pub fn csv_records(path: &Path) -> Vec<BTreeMap<String, String>> {
    let mut r = csv::Reader::from_path(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let h: Vec<String> = r.headers().unwrap().iter().map(String::from).collect();
    r.records()
        .map(|rec| {
            h.iter()
                .cloned()
                .zip(rec.unwrap().iter().map(String::from))
                .collect()
        })
        .collect()
}

/// Every file and folder under `dir`, by path relative to it, with its
/// bytes (folders as `/`): two trees are equal when nothing was written.
pub fn tree(dir: &Path) -> BTreeMap<PathBuf, Vec<u8>> {
    let mut out = BTreeMap::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            let rel = p.strip_prefix(dir).unwrap().to_path_buf();
            if p.is_dir() {
                out.insert(rel, b"/".to_vec());
                stack.push(p);
            } else {
                out.insert(rel, std::fs::read(&p).unwrap());
            }
        }
    }
    out
}

/// A campaign file of the repository (path relative to its root).
pub fn load(path: &str) -> CampaignSpec {
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join(path);
    CampaignSpec::load(&p).unwrap_or_else(|e| panic!("{path}: {e}"))
}

/// The lanes of `draws` under `spec`'s policies, as a campaign runs them.
pub fn lanes_of<'a>(spec: &CampaignSpec, draws: &'a [RunDraw]) -> Vec<Lane<'a>> {
    Lane::of_runs(draws, &spec.policies)
}

/// Every field of a lane's metrics, floats by their bits (NaN marks "never"),
/// so that two metrics compare equal exactly when they are the same bits.
pub fn bits(m: &LaneMetrics) -> String {
    let f = |x: f64| format!("{:016x}", x.to_bits());
    format!(
        "d={} ld={:?} dv={:?} c={} l={} div={} rm={} fr={} cases={} gap={} y={} sep={} str={:?} tc={} td={} fas={} decl={:?}",
        f(m.leader_distance),
        m.leader,
        m.distances.iter().map(|&x| f(x)).collect::<Vec<_>>(),
        m.collision,
        m.lane_departure,
        m.diverged,
        m.vehicles_removed,
        m.wheels_freed,
        m.cases,
        f(m.min_gap),
        f(m.max_abs_y),
        f(m.min_separation),
        m.string
            .iter()
            .map(|w| [w.peak_error, w.min_speed, w.max_speed, w.min_ttc].map(f).join(","))
            .collect::<Vec<_>>(),
        f(m.collision_t),
        f(m.departure_t),
        f(m.false_alarm_scale),
        m.declared_t
            .iter()
            .map(|w| w.map(f).join(","))
            .collect::<Vec<_>>()
    )
}

/// The CPU backend's metrics `a` and the GPU's `b` of one lane on a short
/// horizon: the same bits but for the distances (within 1e-9 m: the GPU's
/// split `X` is summed in `f64` on the host either way, from `f32` parts
/// the two round apart), the collision margin (within 1e-5 m: `f64` on
/// the CPU, `f32` on the GPU), and the string monitors' speeds (within
/// 1e-6 of their value: a speed from the split state's parts, which the
/// two round apart as the distances, a unit in the last place) and times
/// to collision (within 1e-6 of their value or of their reciprocal).
pub fn assert_short_horizon_agrees(a: &LaneMetrics, b: &LaneMetrics, what: &str) {
    let (mut a, mut b) = (a.clone(), b.clone());
    assert!(
        (a.leader_distance - b.leader_distance).abs() < 1e-9,
        "{what}"
    );
    a.leader_distance = 0.0;
    b.leader_distance = 0.0;
    assert_eq!(a.distances.len(), b.distances.len(), "{what}");
    for (x, y) in a.distances.iter().zip(&b.distances) {
        assert!((x - y).abs() < 1e-9, "{what}");
    }
    a.distances.clear();
    b.distances.clear();
    assert!(
        a.min_separation == b.min_separation || (a.min_separation - b.min_separation).abs() < 1e-5,
        "{what}"
    );
    a.min_separation = 0.0;
    b.min_separation = 0.0;
    assert_eq!(a.string.len(), b.string.len(), "{what}");
    for (x, y) in a.string.iter_mut().zip(&mut b.string) {
        for (p, q) in [
            (&mut x.min_speed, &mut y.min_speed),
            (&mut x.max_speed, &mut y.max_speed),
        ] {
            assert!(*p == *q || (*p - *q).abs() <= 1e-6 * p.abs(), "{what}");
            (*p, *q) = (0.0, 0.0);
        }
        // a time to collision is a gap over a closing speed, a difference
        // of two speeds: where it is long the closing speed is small and
        // the speeds' last-place differences weigh more; its reciprocal
        // (closing speed per metre of gap) is what agrees within 1e-6 /s
        let (p, q) = (x.min_ttc, y.min_ttc);
        assert!(
            p == q || (p - q).abs() <= 1e-6 * p.abs() || (1.0 / p - 1.0 / q).abs() <= 1e-6,
            "{what}"
        );
        (x.min_ttc, y.min_ttc) = (0.0, 0.0);
    }
    assert_eq!(bits(&a), bits(&b), "{what}");
}

pub fn run(name: ScenarioName) -> ScenarioResult {
    run_scenario::<f64>(&ScenarioSpec::seed(name)).expect("scenario runs")
}

/// An abrupt fault on (vehicle, wheel), both 1-based.
pub fn fault(
    vehicle: usize,
    wheel: usize,
    component: Component,
    magnitude: f64,
    onset_s: f64,
) -> Fault {
    Fault {
        vehicle: vehicle - 1,
        wheel: wheel - 1,
        component,
        sensor_mode: SensorMode::Bias,
        profile: Profile::Abrupt,
        magnitude,
        onset_s,
    }
}

pub fn column(r: &ScenarioResult, name: &str) -> Vec<f64> {
    r.timeseries
        .column(name)
        .unwrap_or_else(|| panic!("no column {name}"))
}

pub fn last(v: &[f64]) -> f64 {
    *v.last().expect("non-empty")
}

/// True when the environment variable `CI` is set (non-empty, not `0`/`false`).
pub fn ci() -> bool {
    std::env::var("CI").is_ok_and(|v| !v.is_empty() && v != "0" && v != "false")
}

/// Opens a GPU resource for `test`. Without one, the test fails under CI
/// (which installs lavapipe) and prints a notice and passes otherwise.
pub fn adapter_or_skip<T, E: std::fmt::Display>(
    test: &str,
    open: impl FnOnce() -> Result<T, E>,
) -> Option<T> {
    match open() {
        Ok(x) => Some(x),
        Err(e) if ci() => panic!("{test}: CI is set but no adapter could be opened: {e}"),
        Err(e) => {
            eprintln!("{test}: skipped (no adapter; set CI to make this a failure): {e}");
            None
        }
    }
}

/// Starts the binary with `args` (a campaign run into `out`, chunked),
/// waits until `chunks` complete chunk files stand in its staging folder
/// (`.OUT.partial/chunks`), then kills it with SIGKILL: an interrupted
/// campaign for `--resume`. Returns the chunk files left.
pub fn kill_after_chunks(args: &[&str], out: &Path, chunks: usize) -> usize {
    kill_after_chunk_files(args, out, chunks, ".runs.csv")
}

/// [`kill_after_chunks`] counting the chunk files whose names end with
/// `suffix`.
pub fn kill_after_chunk_files<S: AsRef<std::ffi::OsStr>>(
    args: &[S],
    out: &Path,
    chunks: usize,
    suffix: &str,
) -> usize {
    let mut child = command(args)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("the binary starts");
    let name = out.file_name().unwrap().to_string_lossy();
    let dir = out
        .with_file_name(format!(".{name}.partial"))
        .join("chunks");
    let count = || {
        std::fs::read_dir(&dir)
            .map(|d| {
                d.filter(|e| {
                    e.as_ref()
                        .unwrap()
                        .file_name()
                        .to_string_lossy()
                        .ends_with(suffix)
                })
                .count()
            })
            .unwrap_or(0)
    };
    let start = std::time::Instant::now();
    while count() < chunks {
        assert!(start.elapsed().as_secs() < 120, "no chunk written");
        assert!(
            child.try_wait().unwrap().is_none(),
            "finished before it could be killed"
        );
        std::thread::sleep(std::time::Duration::from_millis(10));
    }
    child.kill().unwrap(); // SIGKILL
    child.wait().unwrap();
    count()
}

/// Waits (at most 120 s) for `child` to exit: its exit code and stderr.
pub fn wait_exit(child: &mut std::process::Child) -> (Option<i32>, String) {
    let start = std::time::Instant::now();
    let status = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break s;
        }
        assert!(
            start.elapsed() < std::time::Duration::from_secs(120),
            "did not stop"
        );
        std::thread::sleep(std::time::Duration::from_millis(20));
    };
    let mut err = String::new();
    if let Some(e) = child.stderr.as_mut() {
        std::io::Read::read_to_string(e, &mut err).unwrap();
    }
    (status.code(), err)
}

/// Sends `child` SIGINT (Ctrl-C).
#[cfg(unix)]
pub fn sigint(child: &std::process::Child) {
    let k = Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(k.success());
}

/// A campaign evaluated in process on the CPU backend (all threads): every
/// lane's metrics, every row, and the statistics, as `campaign run`
/// computes them (the same `run_metrics` and `Aggregator`).
pub struct Evaluated {
    pub spec: CampaignSpec,
    pub draws: Vec<RunDraw>,
    /// Per run: the twin's metrics, then one per policy.
    pub lanes: Vec<Vec<LaneMetrics>>,
    /// Per run: one row per policy.
    pub rows: Vec<Vec<platoon::campaign::metrics::RunMetrics>>,
    pub policies: Vec<(
        platoon::reconfig::Policy,
        platoon::campaign::summary::PolicySummary,
    )>,
}

/// [`Evaluated`] of `spec` (its `runs` as given).
pub fn evaluate(spec: CampaignSpec) -> Evaluated {
    use platoon::engine::Backend;
    let cfg = platoon::campaign::runner::batch_config(&spec);
    let draws: Vec<RunDraw> = (0..spec.runs)
        .map(|r| platoon::campaign::sampling::draw_run(&spec, r))
        .collect();
    let backend = platoon::engine::cpu::CpuBackend::new(None).unwrap();
    let metrics = backend
        .run_lanes(&cfg, &Lane::of_runs(&draws, &spec.policies))
        .unwrap();
    let mut agg = platoon::campaign::summary::Aggregator::new(&spec);
    let per = spec.policies.len() + 1;
    let mut rows = Vec::new();
    for (d, m) in draws.iter().zip(metrics.chunks(per)) {
        let r: Vec<_> = spec
            .policies
            .iter()
            .zip(&m[1..])
            .map(|(&p, l)| {
                platoon::campaign::metrics::run_metrics(
                    d,
                    p,
                    l,
                    &m[0],
                    &spec.criteria,
                    &spec.params.geometry(),
                )
            })
            .collect();
        agg.add_run(d, &r);
        rows.push(r);
    }
    Evaluated {
        lanes: metrics.chunks(per).map(<[_]>::to_vec).collect(),
        policies: agg.finish(),
        spec,
        draws,
        rows,
    }
}
