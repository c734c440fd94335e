//! Command-line interface: flags in, a typed request to the library out.

/// An informational line on stderr, left out under `-q/--quiet`.
macro_rules! info {
    ($($t:tt)*) => {
        if !$crate::cli::quiet() {
            eprintln!($($t)*);
        }
    };
}

/// A detail line on stderr, printed only under `-v/--verbose`.
macro_rules! detail {
    ($($t:tt)*) => {
        if $crate::cli::verbose() {
            eprintln!($($t)*);
        }
    };
}

mod bench;
mod campaign;
mod fmu;
mod live;
mod scenario;
mod shell;

use clap::{Parser, Subcommand, ValueEnum};
use platoon::engine::cpu::CpuKernel;
use platoon::Error;
use std::sync::atomic::{AtomicU8, Ordering};

/// How much goes to stderr: 0 quiet, 1 normal, 2 verbose.
static VERBOSITY: AtomicU8 = AtomicU8::new(1);

/// `-q/--quiet`: no progress, no informational lines (errors and warnings still).
pub fn quiet() -> bool {
    VERBOSITY.load(Ordering::Relaxed) == 0
}

/// `-v/--verbose`: more detail on stderr (adapter, chunks, timings).
pub fn verbose() -> bool {
    VERBOSITY.load(Ordering::Relaxed) >= 2
}

/// `--backend` of `campaign run` and `campaign validate`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum BackendChoice {
    /// A hardware GPU if there is one, else the CPU (never a software adapter).
    Auto,
    /// The best adapter, Vulkan first, software ones too (with a warning).
    Gpu,
    /// The CPU (SIMD kernel, rayon over batches).
    Cpu,
}

/// `--gpu-mapping`: what one invocation of the GPU kernel simulates.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum GpuMappingChoice {
    /// One platoon (lane) per invocation.
    Lane,
    /// One vehicle per invocation, the platoon in a workgroup (a barrier per step).
    Vehicle,
}

#[cfg(feature = "gpu")]
impl GpuMappingChoice {
    pub fn mapping(self) -> platoon::engine::gpu_backend::GpuMapping {
        use platoon::engine::gpu_backend::GpuMapping;
        match self {
            GpuMappingChoice::Lane => GpuMapping::Lane,
            GpuMappingChoice::Vehicle => GpuMapping::Vehicle,
        }
    }
}

/// `--cpu-kernel`: the CPU kernel; all give bit-identical results.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum CpuKernelChoice {
    /// The widest SIMD level this CPU has.
    Auto,
    /// AVX-512.
    #[value(name = "avx512")]
    Avx512,
    /// AVX2 with FMA.
    #[value(name = "avx2")]
    Avx2,
    /// SSE2 (every x86-64 CPU).
    Baseline,
    /// One platoon at a time (the reference).
    Scalar,
}

impl CpuKernelChoice {
    /// The engine's kernel; an error naming the flag when this CPU lacks the
    /// instruction set.
    pub fn kernel(self) -> Result<CpuKernel, Error> {
        let name = self
            .to_possible_value()
            .map(|v| v.get_name().to_string())
            .unwrap_or_default();
        CpuKernel::parse(&name).map_err(|m| Error::usage(format!("--cpu-kernel {name}: {m}")))
    }
}

/// `--precision` of `scenario`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum PrecisionChoice {
    /// Single precision (what the GPU kernel uses).
    #[value(name = "f32")]
    F32,
    /// Double precision (the reference).
    #[value(name = "f64")]
    F64,
}

impl PrecisionChoice {
    pub fn name(self) -> &'static str {
        match self {
            PrecisionChoice::F32 => "f32",
            PrecisionChoice::F64 => "f64",
        }
    }
}

#[derive(Parser, Debug)]
#[command(
    name = "platoon",
    version,
    about = "Monte Carlo fault campaigns over multilevel bond-graph models of vehicle platoons"
)]
pub struct Cli {
    /// No progress and no informational lines on stderr (errors and warnings still).
    #[arg(
        short,
        long,
        global = true,
        conflicts_with = "verbose",
        display_order = 900
    )]
    quiet: bool,
    /// More detail on stderr: adapter, chunks, timings.
    #[arg(short, long, global = true, display_order = 901)]
    verbose: bool,
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Runs one of the seed paper's scenarios and writes its full time series.
    Scenario(scenario::ScenarioArgs),
    /// Monte Carlo fault campaigns.
    #[command(subcommand)]
    Campaign(campaign::CampaignCommand),
    /// Prints the fault signature matrix derived from a bond graph model.
    Fsm(FsmArgs),
    /// FMI co-simulation: exports the platoon as an FMU.
    #[command(subcommand)]
    Fmu(fmu::FmuCommand),
    /// Throughput of the batch engine on each available backend.
    Bench(bench::BenchArgs),
    /// Lists the compute adapters found (GPU, software Vulkan, CPU fallback).
    Devices(DevicesArgs),
    /// Writes a shell completion script to stdout.
    Completions(shell::CompletionsArgs),
    /// Writes the man page (roff) to stdout.
    Man(shell::ManArgs),
}

#[derive(clap::Args, Debug)]
struct FsmArgs {
    /// A shipped model name (robucar_wheel, robucar_body, robucar_link) or a model file; default: the RobuCar wheel.
    model: Option<String>,
    /// Machine-readable JSON instead of the table.
    #[arg(long)]
    json: bool,
    /// Cover every minimal redundant relation, not only the paper's two.
    #[arg(long)]
    all_relations: bool,
    /// What-if: add a sensor (detector syntax of the model format, e.g. Df:v@mechanical).
    #[arg(long, value_name = "SENSOR")]
    add_sensor: Vec<String>,
    /// What-if: remove a sensor by name.
    #[arg(long, value_name = "SENSOR")]
    remove_sensor: Vec<String>,
}

#[derive(clap::Args, Debug)]
struct DevicesArgs {
    /// Machine-readable JSON.
    #[arg(long)]
    json: bool,
}

/// Most CPU threads a `--threads` may ask for.
pub use platoon::engine::cpu::MAX_THREADS;

/// Value parsers for numeric flags: with `allow_hyphen_values`, a negative
/// number reaches them and clap's message names the flag and says what is
/// expected ("invalid value '-1' for '--runs <RUNS>': ...").
fn integer(s: &str, what: &str) -> Result<u64, String> {
    let t = s.trim();
    if t.starts_with('-') && t[1..].chars().all(|c| c.is_ascii_digit()) && t.len() > 1 {
        return Err(format!("expected {what}, got a negative number"));
    }
    t.parse::<u64>()
        .map_err(|_| format!("expected {what} (digits only, at most {})", u64::MAX))
}

/// A whole number >= 1.
pub fn positive_u64(s: &str) -> Result<u64, String> {
    match integer(s, "a positive whole number")? {
        0 => Err("expected a positive whole number, got 0".into()),
        n => Ok(n),
    }
}

/// A whole number >= 0.
pub fn non_negative_u64(s: &str) -> Result<u64, String> {
    integer(s, "a non-negative whole number")
}

/// A thread count, 1 to [`MAX_THREADS`].
pub fn thread_count(s: &str) -> Result<usize, String> {
    let n = integer(s, &format!("a thread count from 1 to {MAX_THREADS}"))?;
    if n == 0 || n > MAX_THREADS as u64 {
        return Err(format!(
            "expected a thread count from 1 to {MAX_THREADS}, got {n}"
        ));
    }
    Ok(n as usize)
}

/// A finite number > 0.
pub fn positive_f64(s: &str) -> Result<f64, String> {
    match s.trim().parse::<f64>() {
        Ok(x) if x.is_finite() && x > 0.0 => Ok(x),
        Ok(x) => Err(format!("expected a positive finite number, got {x}")),
        Err(_) => Err("expected a positive finite number".into()),
    }
}

/// Runs the CLI; returns the process exit code.
pub fn main() -> i32 {
    let cli = match Cli::try_parse() {
        Ok(c) => c,
        Err(e) => {
            let code = if e.use_stderr() { 2 } else { 0 };
            let _ = e.print();
            return code;
        }
    };
    match run(cli) {
        Ok(()) => 0,
        Err(e) => {
            eprintln!("error: {e}");
            e.exit_code()
        }
    }
}

fn run(cli: Cli) -> Result<(), Error> {
    let level = if cli.quiet {
        0
    } else if cli.verbose {
        2
    } else {
        1
    };
    VERBOSITY.store(level, Ordering::Relaxed);
    match cli.command {
        Command::Completions(a) => shell::completions(a),
        Command::Man(a) => shell::man(a),
        Command::Scenario(a) => scenario::run(a),
        Command::Campaign(c) => campaign::run(c),
        Command::Bench(a) => bench::run(a),
        Command::Fmu(c) => fmu::run(c),
        Command::Fsm(a) => {
            let req = platoon::bondgraph::FsmRequest {
                model: a.model,
                json: a.json,
                all_relations: a.all_relations,
                add_sensor: a.add_sensor,
                remove_sensor: a.remove_sensor,
            };
            let text = platoon::bondgraph::fsm_command(&req)?;
            println!("{}", text.trim_end());
            Ok(())
        }
        Command::Devices(a) => devices(a.json),
    }
}

/// `platoon devices [--json]`: the list of `platoon::engine::devices_json`.
fn devices(json: bool) -> Result<(), Error> {
    let all = platoon::engine::devices_json()?;
    if json {
        let text = serde_json::to_string_pretty(&all)
            .map_err(|e| Error::json("writing the device list", e))?;
        println!("{text}");
        return Ok(());
    }
    let gpus: Vec<_> = all.iter().filter(|d| d["kind"] == "gpu").collect();
    if !cfg!(feature = "gpu") {
        println!("built without the `gpu` feature: only the CPU backend is available");
    } else if gpus.is_empty() {
        println!("no GPU or software Vulkan adapter found; the CPU backend is always available");
    }
    let s = |v: &serde_json::Value| v.as_str().unwrap_or("?").to_string();
    for d in gpus {
        println!(
            "{} [{}] backend {} driver {}{}",
            s(&d["name"]),
            s(&d["device_type"]),
            s(&d["backend"]),
            s(&d["driver"]),
            if d["hardware"] == true {
                ""
            } else {
                " (software)"
            }
        );
    }
    let threads = all.last().map_or(1, |c| c["threads"].as_u64().unwrap_or(1));
    println!("cpu: {threads} threads (rayon), always available");
    Ok(())
}
