//! `platoon._platoon`: the small Rust layer of the `platoon` Python package.
//!
//! Every function here parses its arguments and calls the same library
//! functions as the CLI (src/cli): a campaign is `platoon::jobs`' one
//! orchestration, whose messages name the Python arguments. It hands plain data (paths, CSV bytes,
//! JSON text) to the Python layer (python/platoon/__init__.py), which builds
//! the DataFrames. The engine runs on a Rust thread with the GIL released;
//! the calling thread waits in 50 ms slices, checking for signals, so that
//! Ctrl-C stops a campaign at its next chunk boundary.

use platoon::campaign::CampaignSpec;
use platoon::engine::cpu::{check_threads, CpuBackend, CpuKernel};
use platoon::engine::Backend;
use platoon::jobs::{self, CampaignDone, CampaignJob};
use platoon::reconfig::ReconfigurationPolicy;
use platoon::report;
use platoon::store;
use platoon::Error;
use platoon::Names;
use pyo3::create_exception;
use pyo3::exceptions::{PyKeyboardInterrupt, PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyBytes;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{mpsc, Arc};
use std::time::Duration;

create_exception!(
    _platoon,
    InputError,
    PyValueError,
    "Bad input: what the CLI exits with code 2 on (a bad campaign file, \
     with its file:line:col, or a bad argument value)."
);
create_exception!(
    _platoon,
    PlatoonError,
    PyRuntimeError,
    "Any other failure of the engine (I/O, GPU, a replay that differs)."
);

/// The Python exception of a library error: the CLI's exit code 2 is
/// `InputError`, an interruption (130) `KeyboardInterrupt`, the rest `PlatoonError`.
fn py_err(e: Error) -> PyErr {
    let msg = e.to_string();
    match e.exit_code() {
        2 => InputError::new_err(msg),
        130 => PyKeyboardInterrupt::new_err(msg),
        _ => PlatoonError::new_err(msg),
    }
}

/// How often the waiting thread wakes to check for signals.
const SLICE: Duration = Duration::from_millis(50);

/// Runs `job` on a Rust thread while this thread waits with the GIL
/// released, waking every [`SLICE`] to deliver progress events to `on_event`
/// and to check for signals. On KeyboardInterrupt (or an exception from
/// `on_event`) `cancel` is set, the job is waited for (it stops at its next
/// chunk boundary) and the exception is raised.
fn run_engine<T, E>(
    py: Python<'_>,
    cancel: Arc<AtomicBool>,
    job: impl FnOnce(mpsc::Sender<E>) -> platoon::Result<T> + Send + 'static,
    mut on_event: impl FnMut(Python<'_>, E) -> PyResult<()>,
) -> PyResult<T>
where
    T: Send + 'static,
    E: Send + 'static,
{
    let (tx, rx) = mpsc::channel::<E>();
    let handle = std::thread::Builder::new()
        .name("platoon-engine".into())
        .spawn(move || job(tx))
        .map_err(|e| PlatoonError::new_err(format!("starting the engine thread: {e}")))?;
    let mut pending: Option<PyErr> = None;
    let mut rx = Some(rx);
    loop {
        // the receiver goes into the detached closure and back (it is not Sync)
        let r = rx.take().expect("the receiver is put back after each wait");
        let (r, got) = py.detach(move || {
            let got = r.recv_timeout(SLICE);
            (r, got)
        });
        rx = Some(r);
        match got {
            Ok(ev) => {
                if pending.is_none() {
                    if let Err(e) = on_event(py, ev) {
                        cancel.store(true, Ordering::SeqCst);
                        pending = Some(e);
                    }
                }
            }
            Err(mpsc::RecvTimeoutError::Timeout) => {}
            Err(mpsc::RecvTimeoutError::Disconnected) => break,
        }
        if pending.is_none() {
            if let Err(e) = py.check_signals() {
                cancel.store(true, Ordering::SeqCst);
                pending = Some(e);
            }
        }
    }
    let r = py
        .detach(|| handle.join())
        .map_err(|_| PlatoonError::new_err("the engine thread panicked"))?;
    if let Some(e) = pending {
        return Err(e);
    }
    r.map_err(py_err)
}

/// The CPU kernel of `cpu_kernel` ("auto", "avx512", "avx2", "baseline",
/// "scalar"), as the CLI's `--cpu-kernel` chooses it.
fn cpu_kernel_of(name: &str) -> platoon::Result<CpuKernel> {
    CpuKernel::parse(name).map_err(|m| Error::usage(format!("cpu_kernel={name:?}: {m}")))
}

/// The backend for `backend` ("auto", "cpu" or "gpu"), as the CLI's
/// `--backend` chooses it: auto takes a hardware GPU, else the CPU.
fn open_backend(
    kind: &str,
    threads: Option<usize>,
    cpu_kernel: CpuKernel,
) -> platoon::Result<Box<dyn Backend>> {
    let cpu = || -> platoon::Result<Box<dyn Backend>> {
        Ok(Box::new(CpuBackend::with_kernel(threads, cpu_kernel)?))
    };
    match kind {
        "cpu" => cpu(),
        "gpu" => gpu_backend(false),
        "auto" => match gpu_backend(true) {
            Ok(b) => Ok(b),
            Err(_) => cpu(),
        },
        other => Err(Error::usage(format!(
            "backend={other:?}: expected \"auto\", \"cpu\" or \"gpu\""
        ))),
    }
}

#[cfg(feature = "gpu")]
fn gpu_backend(require_hardware: bool) -> platoon::Result<Box<dyn Backend>> {
    Ok(Box::new(platoon::engine::gpu_backend::GpuBackend::new(
        require_hardware,
    )?))
}

#[cfg(not(feature = "gpu"))]
fn gpu_backend(_require_hardware: bool) -> platoon::Result<Box<dyn Backend>> {
    Err(Error::Other(
        "this build has no GPU backend (built without the `gpu` feature)".into(),
    ))
}

/// Reads a campaign file as `campaign run FILE` does.
fn read_source(path: &Path) -> platoon::Result<Vec<u8>> {
    std::fs::read(path).map_err(|e| Error::Input {
        path: path.to_path_buf(),
        line: 1,
        column: 1,
        message: format!("cannot read: {e}"),
    })
}

/// The campaign of `source` (its bytes `text`, else the file read), with
/// `runs` and `seed` applied and its work checked for `shard`'s runs, as
/// `campaign run` and `campaign validate` check it: `(spec, bytes, runs)`.
fn checked_spec(
    source: &Path,
    text: Option<Vec<u8>>,
    runs: Option<u64>,
    seed: Option<u64>,
    shard: Option<(u64, u64)>,
) -> PyResult<(CampaignSpec, Vec<u8>, std::ops::Range<u64>)> {
    if let Some((k, n)) = shard {
        if n == 0 || k == 0 || k > n {
            return Err(InputError::new_err(format!(
                "shard=({k}, {n}): expected (K, N) with 1 <= K <= N, e.g. (2, 8)"
            )));
        }
    }
    let bytes = match text {
        Some(b) => b,
        None => read_source(source).map_err(py_err)?,
    };
    let mut spec = CampaignSpec::from_bytes(source, &bytes).map_err(py_err)?;
    let range = jobs::apply_overrides(&mut spec, source, runs, seed, shard, false, Names::PYTHON)
        .map_err(py_err)?;
    Ok((spec, bytes, range))
}

/// TOML text of a campaign given as JSON (the Python dict, serialised by
/// `json.dumps`).
#[pyfunction]
fn toml_of_json(json: &str) -> PyResult<String> {
    let v: toml::Table = serde_json::from_str(json)
        .map_err(|e| InputError::new_err(format!("<dict>: not a campaign table: {e}")))?;
    toml::to_string(&v)
        .map_err(|e| InputError::new_err(format!("<dict>: cannot be written as TOML: {e}")))
}

/// Runs a campaign into `out` (which must not exist, unless `resume`) and
/// returns the committed folder. `source` names the campaign in messages;
/// `text`, when given, is the campaign (else `source` is read).
/// `progress(done, total, resumed)` is called after each chunk.
#[pyfunction]
#[pyo3(signature = (source, text, out, runs, seed, backend, threads, chunk, resume, progress, format, shard=None, cpu_kernel="auto"))]
#[allow(clippy::too_many_arguments)]
fn run_campaign(
    py: Python<'_>,
    source: PathBuf,
    text: Option<Vec<u8>>,
    out: PathBuf,
    runs: Option<u64>,
    seed: Option<u64>,
    backend: String,
    threads: Option<usize>,
    chunk: usize,
    resume: bool,
    progress: Option<Py<PyAny>>,
    format: String,
    shard: Option<(u64, u64)>,
    cpu_kernel: &str,
) -> PyResult<PathBuf> {
    check_threads(threads).map_err(py_err)?;
    let cpu_kernel = cpu_kernel_of(cpu_kernel).map_err(py_err)?;
    let format = platoon::campaign::rows::Format::from_name(&format).ok_or_else(|| {
        InputError::new_err(format!(
            "format={format:?}: expected 'csv', 'parquet' or 'both'"
        ))
    })?;
    let (spec, bytes, _) = checked_spec(&source, text, runs, seed, shard)?;
    store::check_out_dir_named(&out, Names::PYTHON).map_err(py_err)?;
    let cancel = Arc::new(AtomicBool::new(false));
    let stop = cancel.clone();
    let job = move |tx: mpsc::Sender<Event>| -> platoon::Result<PathBuf> {
        let job = CampaignJob {
            spec: &spec,
            campaign_toml: &bytes,
            out: &out,
            resume,
            shard,
            chunk_runs: chunk,
            format,
            names: Names::PYTHON,
        };
        let mut progress = Chunks(tx);
        match jobs::run_campaign_into(
            &job,
            || open_backend(&backend, threads, cpu_kernel),
            &stop,
            &mut progress,
        )? {
            CampaignDone::Complete(dir)
            | CampaignDone::Ran { dir, .. }
            | CampaignDone::Rare { dir, .. } => Ok(dir),
        }
    };
    let mut resumed = 0;
    run_engine(py, cancel, job, |py, ev| match ev {
        Event::Warn(m) => warn(py, &m),
        Event::Runs { done, total, chunk } => {
            if let Some(r) = chunk {
                resumed = r;
            }
            match &progress {
                Some(f) => f.call1(py, (done, total, resumed)).map(|_| ()),
                None => Ok(()),
            }
        }
    })
}

/// `campaign search FILE`: the worst-case search of the campaign into
/// `out` (which must not exist); returns the committed folder.
/// `progress(done, total)` hears the runs of both methods as they finish.
#[pyfunction]
#[pyo3(signature = (source, text, out, seed, event, policy, budget, top, backend, threads, progress, cpu_kernel="auto"))]
#[allow(clippy::too_many_arguments)]
fn search(
    py: Python<'_>,
    source: PathBuf,
    text: Option<Vec<u8>>,
    out: PathBuf,
    seed: Option<u64>,
    event: Option<String>,
    policy: Option<String>,
    budget: u64,
    top: usize,
    backend: String,
    threads: Option<usize>,
    progress: Option<Py<PyAny>>,
    cpu_kernel: &str,
) -> PyResult<PathBuf> {
    use platoon::campaign::search::SearchSettings;
    check_threads(threads).map_err(py_err)?;
    let cpu_kernel = cpu_kernel_of(cpu_kernel).map_err(py_err)?;
    let (spec, bytes, _) = checked_spec(&source, text, None, seed, None)?;
    let settings = SearchSettings::of(
        &spec,
        event.as_deref(),
        policy.as_deref(),
        budget,
        top,
        Names::PYTHON,
    )
    .map_err(py_err)?;
    let job = jobs::SearchJob {
        spec: &spec,
        campaign_toml: &bytes,
        settings: &settings,
        out: &out,
        names: Names::PYTHON,
    };
    jobs::check_search(&job).map_err(py_err)?;
    let cancel = Arc::new(AtomicBool::new(false));
    let stop = cancel.clone();
    let job = move |tx: mpsc::Sender<Event>| -> platoon::Result<PathBuf> {
        let job = jobs::SearchJob {
            spec: &spec,
            campaign_toml: &bytes,
            settings: &settings,
            out: &out,
            names: Names::PYTHON,
        };
        let mut progress = Chunks(tx);
        jobs::run_search_into(
            &job,
            || open_backend(&backend, threads, cpu_kernel),
            &stop,
            &mut progress,
        )?;
        Ok(out)
    };
    run_engine(py, cancel, job, |py, ev| match ev {
        Event::Warn(m) => warn(py, &m),
        Event::Runs { done, total, .. } => match &progress {
            Some(f) => f.call1(py, (done, total)).map(|_| ()),
            None => Ok(()),
        },
    })
}

/// What the engine thread tells the waiting Python thread.
enum Event {
    /// A `RuntimeWarning` to raise through `warnings` (a software adapter).
    Warn(String),
    /// `done` of `total` runs; `chunk`: `Some(resumed)` at a chunk's end.
    Runs {
        done: u64,
        total: u64,
        chunk: Option<u64>,
    },
}

/// `warnings.warn(message, RuntimeWarning)` from the caller's frame.
fn warn(py: Python<'_>, message: &str) -> PyResult<()> {
    let text = std::ffi::CString::new(message.replace('\0', " ")).expect("the NULs are replaced");
    PyErr::warn(
        py,
        &py.get_type::<pyo3::exceptions::PyRuntimeWarning>(),
        &text,
        1,
    )
}

/// The job's progress, sent to the waiting Python thread.
struct Chunks(mpsc::Sender<Event>);

impl jobs::Progress for Chunks {
    fn started(&mut self, backend: &dyn Backend, _staging: &Path) {
        if let Some(m) = platoon::engine::software_adapter_note(backend, Names::PYTHON) {
            let _ = self.0.send(Event::Warn(m));
        }
    }
    fn chunk(&mut self, done: u64, total: u64, resumed: u64) {
        let _ = self.0.send(Event::Runs {
            done,
            total,
            chunk: Some(resumed),
        });
    }
    fn running(&mut self, done: u64, total: u64) {
        let _ = self.0.send(Event::Runs {
            done,
            total,
            chunk: None,
        });
    }
}

/// `campaign merge --out OUT DIRS...`: the shard folders merged into
/// `out`; returns the committed folder. `format`: `None` is the shards' own.
#[pyfunction]
#[pyo3(signature = (dirs, out, format))]
fn merge(
    py: Python<'_>,
    dirs: Vec<PathBuf>,
    out: PathBuf,
    format: Option<String>,
) -> PyResult<PathBuf> {
    let format = match format {
        None => None,
        Some(f) => Some(
            platoon::campaign::rows::Format::from_name(&f).ok_or_else(|| {
                InputError::new_err(format!("format={f:?}: expected 'csv', 'parquet' or 'both'"))
            })?,
        ),
    };
    let cancel = Arc::new(AtomicBool::new(false));
    let job = move |_tx: mpsc::Sender<()>| {
        Ok(jobs::merge_into(&dirs, &out, format, Names::PYTHON)?
            .dir()
            .to_path_buf())
    };
    run_engine(py, cancel, job, |_, ()| Ok(()))
}

/// One of the seed paper's scenarios, as `platoon scenario NAME` runs it:
/// `(timeseries.csv bytes, summary.json text)`, nothing written.
#[pyfunction]
#[pyo3(signature = (name, duration, dt, precision, lane_keeping))]
fn scenario(
    py: Python<'_>,
    name: &str,
    duration: Option<f64>,
    dt: Option<f64>,
    precision: &str,
    lane_keeping: bool,
) -> PyResult<(Py<PyBytes>, String)> {
    use platoon::sim::{run_scenario, ScenarioName, ScenarioSpec};
    let name = ScenarioName::parse(name).map_err(py_err)?;
    let mut spec = ScenarioSpec::seed(name);
    if let Some(d) = duration {
        spec.run.duration = d;
    }
    if let Some(dt) = dt {
        spec.run.dt = dt;
        spec.output_period = spec.output_period.max(dt);
        spec.run.diag_period = spec.run.diag_period.max(dt);
    }
    if lane_keeping {
        spec.run.lateral = Some(platoon::model::platoon::LateralControl::default());
    }
    spec.validate_named(platoon::Names::PYTHON)
        .map_err(py_err)?;
    let f32_precision = match precision {
        "f32" => true,
        "f64" => false,
        other => {
            return Err(InputError::new_err(format!(
                "precision={other:?}: expected \"f32\" or \"f64\""
            )))
        }
    };
    let cancel = Arc::new(AtomicBool::new(false));
    let job = move |_tx: mpsc::Sender<()>| {
        let r = if f32_precision {
            run_scenario::<f32>(&spec)?
        } else {
            run_scenario::<f64>(&spec)?
        };
        let csv = report::scenario::timeseries_csv(&r)?;
        let summary = report::scenario::summary_json(&r);
        Ok((csv, summary.to_string()))
    };
    let (csv, summary) = run_engine(py, cancel, job, |_, ()| Ok(()))?;
    Ok((PyBytes::new(py, &csv).unbind(), summary))
}

/// The fault signature matrix as `platoon fsm --json` prints it.
#[pyfunction]
#[pyo3(signature = (model, all_relations, add_sensor, remove_sensor))]
fn fsm(
    model: Option<String>,
    all_relations: bool,
    add_sensor: Vec<String>,
    remove_sensor: Vec<String>,
) -> PyResult<String> {
    let req = platoon::bondgraph::FsmRequest {
        model,
        json: true,
        all_relations,
        add_sensor,
        remove_sensor,
    };
    platoon::bondgraph::fsm_command(&req).map_err(py_err)
}

/// `campaign replay DIR --run N [--policy P]` without writing:
/// `(timeseries.csv bytes, summary.json text, replay JSON text)`.
#[pyfunction]
#[pyo3(signature = (dir, run, policy, point))]
fn replay(
    py: Python<'_>,
    dir: PathBuf,
    run: u64,
    policy: Option<String>,
    point: Option<u64>,
) -> PyResult<(Py<PyBytes>, String, String)> {
    use platoon::campaign::replay;
    let plan = replay::plan(&dir, run, policy.as_deref(), point, platoon::Names::PYTHON)
        .map_err(py_err)?;
    let cancel = Arc::new(AtomicBool::new(false));
    let job = move |_tx: mpsc::Sender<()>| {
        let r = replay::replay(&plan)?;
        let info = replay::replay_json(&plan, &r);
        let csv = report::scenario::timeseries_csv(&r.result)?;
        let summary = report::scenario::summary_json(&r.result);
        Ok((csv, summary.to_string(), info.to_string()))
    };
    let (csv, summary, info) = run_engine(py, cancel, job, |_, ()| Ok(()))?;
    Ok((PyBytes::new(py, &csv).unbind(), summary, info))
}

/// `campaign calibrate FILE --json`: the JSON object's text.
#[pyfunction]
#[pyo3(signature = (path, false_alarm_rate, confidence, runs, seed, threads))]
fn calibrate(
    py: Python<'_>,
    path: PathBuf,
    false_alarm_rate: f64,
    confidence: f64,
    runs: Option<u64>,
    seed: Option<u64>,
    threads: Option<usize>,
) -> PyResult<String> {
    check_threads(threads).map_err(py_err)?;
    let bytes = read_source(&path).map_err(py_err)?;
    let mut spec = CampaignSpec::from_bytes(&path, &bytes).map_err(py_err)?;
    if let Some(r) = runs {
        spec.runs = r;
    }
    if let Some(s) = seed {
        spec.seed = s;
    }
    let cancel = Arc::new(AtomicBool::new(false));
    let job = move |_tx: mpsc::Sender<()>| {
        let backend = CpuBackend::new(threads)?;
        let run = platoon::campaign::calibrate::calibrate_file(
            &spec,
            &path,
            runs.map(|_| "runs"),
            &backend,
            false_alarm_rate,
            confidence,
        )?;
        serde_json::to_string_pretty(&run.to_json()?).map_err(|e| Error::Other(e.to_string()))
    };
    run_engine(py, cancel, job, |_, ()| Ok(()))
}

/// `platoon devices --json`: the JSON list's text.
#[pyfunction]
fn devices() -> PyResult<String> {
    let all = platoon::engine::devices_json().map_err(py_err)?;
    serde_json::to_string(&all).map_err(|e| PlatoonError::new_err(e.to_string()))
}

/// `campaign validate FILE`: everything `run_campaign` checks, the work, and
/// (with `calibrate_s`) a time estimate measured on the backend; the JSON
/// object's text. Nothing is written.
#[pyfunction]
#[pyo3(signature = (source, text, runs, seed, shard, backend, threads, cpu_kernel, calibrate_s))]
#[allow(clippy::too_many_arguments)]
fn validate(
    py: Python<'_>,
    source: PathBuf,
    text: Option<Vec<u8>>,
    runs: Option<u64>,
    seed: Option<u64>,
    shard: Option<(u64, u64)>,
    backend: String,
    threads: Option<usize>,
    cpu_kernel: &str,
    calibrate_s: Option<f64>,
) -> PyResult<String> {
    use platoon::campaign::estimate;
    check_threads(threads).map_err(py_err)?;
    let cpu_kernel = cpu_kernel_of(cpu_kernel).map_err(py_err)?;
    let (spec, _, range) = checked_spec(&source, text, runs, seed, shard)?;
    if let Some(c) = calibrate_s {
        if !(c.is_finite() && (0.01..=60.0).contains(&c)) {
            return Err(InputError::new_err(format!(
                "calibrate_s={c}: expected a number of seconds from 0.01 to 60"
            )));
        }
    }
    let mut v = serde_json::json!({
        "campaign": spec.name,
        "source": source.display().to_string(),
        "sha256": spec.sha256,
        "seed": spec.seed,
        "runs": range.end - range.start,
        "campaign_runs": spec.runs,
        "shard": shard.map(|(k, n)| vec![k, n]),
        "run_range": [range.start, range.end],
        "policies": spec.policies.iter().map(|p| p.name()).collect::<Vec<_>>(),
        "points": spec.point_count(),
        "lanes": estimate::lanes(&spec, &range) as u64,
        "steps_per_lane": estimate::steps_per_lane(&spec),
        "platoon_steps": estimate::platoon_steps(&spec, &range),
        "roc_levels": spec.roc.as_ref().map_or(0, |r| r.scales.len()),
        "estimate": serde_json::Value::Null,
    });
    let (Some(c), true) = (calibrate_s, range.end > range.start) else {
        return Ok(v.to_string());
    };
    let cancel = Arc::new(AtomicBool::new(false));
    let job = move |_tx: mpsc::Sender<()>| {
        let b = open_backend(&backend, threads, cpu_kernel)?;
        let cal = estimate::calibrate(&spec, b.as_ref(), &range, c)?;
        let work = estimate::platoon_steps(&spec, &range);
        Ok(serde_json::json!({
            "seconds": work / cal.platoon_steps_per_s,
            "platoon_steps_per_s": cal.platoon_steps_per_s,
            "backend": b.kind(),
            "adapter": b.adapter(),
            "calibration_lanes": cal.lanes,
            "calibration_steps": cal.steps,
            "calibration_seconds": cal.seconds,
            "includes_writing": false,
        }))
    };
    v["estimate"] = run_engine(py, cancel, job, |_, ()| Ok(()))?;
    Ok(v.to_string())
}

#[pymodule]
fn _platoon(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("InputError", m.py().get_type::<InputError>())?;
    m.add("PlatoonError", m.py().get_type::<PlatoonError>())?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add_function(wrap_pyfunction!(toml_of_json, m)?)?;
    m.add_function(wrap_pyfunction!(run_campaign, m)?)?;
    m.add_function(wrap_pyfunction!(search, m)?)?;
    m.add_function(wrap_pyfunction!(merge, m)?)?;
    m.add_function(wrap_pyfunction!(scenario, m)?)?;
    m.add_function(wrap_pyfunction!(fsm, m)?)?;
    m.add_function(wrap_pyfunction!(replay, m)?)?;
    m.add_function(wrap_pyfunction!(calibrate, m)?)?;
    m.add_function(wrap_pyfunction!(devices, m)?)?;
    m.add_function(wrap_pyfunction!(validate, m)?)?;
    Ok(())
}
