//! Batch backends: many independent platoon runs ("lanes") at once.
//!
//! A lane is one (run, policy) pair, or the run's fault-free reference. Every
//! backend produces the same [`LaneMetrics`] for the same [`Lane`]: the CPU
//! backend ([`cpu`]) runs the SIMD kernel ([`simd`]: the `f32` model of
//! `sim::PlatoonSim`, bit for bit, many lanes per batch) over rayon; the GPU
//! backend runs `shaders/kernel.wgsl`, which mirrors it function by function.
//! No backend writes trajectories: only these per-run metrics.

pub mod bench;
pub mod cpu;
pub mod flops;
#[cfg(feature = "gpu")]
pub mod gpu;
#[cfg(feature = "gpu")]
pub mod gpu_backend;
#[cfg(feature = "gpu")]
pub mod layout;
pub mod simd;
#[cfg(feature = "gpu")]
pub mod wgsl;

use crate::faults::Fault;
use crate::model::MotorParams;
use crate::reconfig::Policy;
pub use crate::sim::LaneInputs;
use crate::sim::{RunSpec, SensorNoise};
use crate::Names;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::mpsc;
use std::time::Duration;

/// What is shared by every lane of a campaign.
#[derive(Debug, Clone)]
pub struct BatchConfig {
    /// The run template: parameters, step, horizon, thresholds, leader profile.
    pub template: RunSpec,
    pub seed: u64,
    /// Sensor noise standard deviations (current [A], speed [rad/s]).
    pub noise_std: (f64, f64),
    /// Track each lane's [`LaneMetrics::false_alarm_scale`] (CPU backend
    /// only; `campaign calibrate`). Off, the kernels do nothing more.
    pub track_false_alarm_scale: bool,
    /// Threshold scales of the shadow diagnosers of a threshold ROC
    /// (`[fdi] roc`; `sim::roc_shadows::RocShadows`), ascending; empty: none, and
    /// the kernels do nothing more.
    pub roc_scales: Vec<f64>,
}

/// The random draws of one run, shared by all its lanes (common random numbers).
#[derive(Debug, Clone, PartialEq)]
pub struct RunDraw {
    pub run: u64,
    /// Actual drive parameters per vehicle and wheel.
    pub plant: Vec<[MotorParams; 4]>,
    pub faults: Vec<Fault>,
}

/// What a lane may set for itself instead of taking it from the
/// [`BatchConfig`]: the settings that the step loop already takes per lane
/// ([`LaneInputs`]), so that the lanes of sweep points differing only in
/// them share one launch of a backend that [`Backend::per_lane_settings`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LaneSettings {
    pub thresholds: crate::fdi::Thresholds,
    /// Sensor noise standard deviations (current [A], speed [rad/s]).
    pub noise_std: (f64, f64),
}

/// One simulation to run.
#[derive(Debug, Clone, Copy)]
pub struct Lane<'a> {
    pub draw: &'a RunDraw,
    /// `None`: the fault-free, noise-free reference (policy `none`).
    pub policy: Option<Policy>,
    /// `None`: the batch configuration's thresholds and noise.
    pub settings: Option<LaneSettings>,
}

impl<'a> Lane<'a> {
    /// The lanes of a campaign's runs, run by run: the fault-free reference,
    /// then one lane per policy (the layout `campaign::runner` reads back).
    pub fn of_runs(draws: &'a [RunDraw], policies: &[Policy]) -> Vec<Lane<'a>> {
        Self::of_runs_with(draws, policies, None)
    }

    /// [`Lane::of_runs`] with `settings` on every lane.
    pub fn of_runs_with(
        draws: &'a [RunDraw],
        policies: &[Policy],
        settings: Option<LaneSettings>,
    ) -> Vec<Lane<'a>> {
        draws
            .iter()
            .flat_map(|d| {
                std::iter::once(Lane::new(d, None).with(settings)).chain(
                    policies
                        .iter()
                        .map(move |&p| Lane::new(d, Some(p)).with(settings)),
                )
            })
            .collect()
    }

    /// A lane of `draw` under `policy` with the batch's settings.
    pub fn new(draw: &'a RunDraw, policy: Option<Policy>) -> Lane<'a> {
        Lane {
            draw,
            policy,
            settings: None,
        }
    }

    /// This lane with `settings`.
    pub fn with(self, settings: Option<LaneSettings>) -> Lane<'a> {
        Lane { settings, ..self }
    }
}

/// What a lane reports (the same from every backend).
#[derive(Debug, Clone, PartialEq)]
pub struct LaneMetrics {
    /// Distance travelled by the final platoon leader [m]
    /// (`distances[leader]`; 0 without a leader).
    pub leader_distance: f64,
    /// The final platoon leader: the first vehicle not removed (`None`
    /// when every vehicle was removed).
    pub leader: Option<usize>,
    /// Distance each vehicle travelled in `X` [m] (its final `X` minus its
    /// initial one), by vehicle: what the progress ratio compares the final
    /// leader with, the same vehicle of the fault-free twin.
    pub distances: Vec<f64>,
    pub collision: bool,
    pub lane_departure: bool,
    pub diverged: bool,
    pub vehicles_removed: u32,
    pub wheels_freed: u32,
    /// Bit per reconfiguration case used: I, II, III, free, remove.
    pub cases: u32,
    pub min_gap: f64,
    pub max_abs_y: f64,
    /// Smallest separation of two footprints at a diagnosis sample
    /// (`sim::supervisor::Monitor::min_separation`): the collision margin
    /// [m]. The CPU computes it in `f64`, the GPU in `f32`: not bit for
    /// bit (3.2e-5 m apart at worst on the parity campaigns).
    pub min_separation: f64,
    /// What the string monitors saw of each vehicle
    /// (`sim::Platoons::watch_string`), by vehicle; the GPU's
    /// speeds and times to collision may be a few units in the last place
    /// of `f32` from the CPU's (docs/model.md, string stability).
    pub string: Vec<crate::mission::VehicleString>,
    /// First collision time (NaN: none).
    pub collision_t: f64,
    /// First lane departure of a member (NaN: none).
    pub departure_t: f64,
    /// When each wheel was declared faulty, `[vehicle][wheel]` (NaN: never).
    pub declared_t: Vec<[f64; 4]>,
    /// The threshold scale above which this run raises no false alarm
    /// (`sim::false_alarm::FalseAlarmScale`; NaN where
    /// not tracked).
    pub false_alarm_scale: f64,
    /// The shadow diagnosers' declaration times, `[level][vehicle][wheel]`
    /// (NaN: never; empty without [`BatchConfig::roc_scales`]).
    pub roc_declared_t: Vec<Vec<[f64; 4]>>,
}

impl LaneMetrics {
    /// The metrics of a finished run from its supervisor (decisions,
    /// reconfigurations, monitors), the distance each of its `n` vehicles
    /// travelled and what its string monitors saw of each.
    pub fn from_supervisor(
        sup: &crate::sim::supervisor::Supervisor,
        n: usize,
        distances: Vec<f64>,
        diverged: bool,
        string: Vec<crate::mission::VehicleString>,
    ) -> LaneMetrics {
        let m = &sup.monitor;
        let leader = sup.leader();
        LaneMetrics {
            leader_distance: leader.map(|l| distances[l]).unwrap_or(0.0),
            leader,
            distances,
            collision: m.collision.is_some(),
            lane_departure: m.lane_departure.is_some(),
            diverged,
            vehicles_removed: (0..n).filter(|&v| sup.config(v).removed).count() as u32,
            wheels_freed: (0..n).map(|v| sup.config(v).freed.len()).sum(),
            cases: sup
                .reconfigurations
                .iter()
                .fold(0, |acc, r| acc | LaneMetrics::case_bit(r.case)),
            min_gap: m.min_gap,
            max_abs_y: m.max_abs_y,
            min_separation: m.min_separation,
            string,
            collision_t: m.collision.map(|c| c.0).unwrap_or(f64::NAN),
            departure_t: m.lane_departure.map(|d| d.0).unwrap_or(f64::NAN),
            declared_t: (0..n)
                .map(|v| std::array::from_fn(|j| sup.declared_at(v, j).unwrap_or(f64::NAN)))
                .collect(),
            false_alarm_scale: f64::NAN,
            roc_declared_t: Vec::new(),
        }
    }

    /// Bit of a case label in [`LaneMetrics::cases`].
    pub fn case_bit(label: &str) -> u32 {
        match label {
            "I" => 1,
            "II" => 2,
            "III" => 4,
            "free" => 8,
            _ => 16,
        }
    }
}

impl BatchConfig {
    /// What the step loop (CPU) and the lane buffer (GPU) take of a lane:
    /// its run's drive parameters, and under a policy its faults and sensor
    /// noise; the reference lane has neither, under policy `none`.
    pub fn lane_inputs<'a>(&self, lane: &Lane<'a>) -> LaneInputs<'a> {
        let draw = lane.draw;
        let (thresholds, noise_std) = match lane.settings {
            Some(s) => (s.thresholds, s.noise_std),
            None => (self.template.thresholds, self.noise_std),
        };
        let (faults, policy, noise): (&'a [Fault], _, _) = match lane.policy {
            Some(p) => (
                &draw.faults,
                p,
                Some(SensorNoise {
                    current_std: noise_std.0,
                    speed_std: noise_std.1,
                    seed: self.seed,
                    run: draw.run,
                }),
            ),
            None => (&[], Policy::None, None),
        };
        LaneInputs {
            plant: Some(&draw.plant),
            faults,
            policy,
            noise,
            thresholds,
        }
        .without_silent_noise()
    }

    /// A lane as a whole `RunSpec` of its own (the template with the
    /// lane's inputs), for recording that one run as a scenario
    /// (`campaign replay`): `PlatoonSim::new` of it steps exactly the lane.
    pub fn lane_run_spec(&self, lane: &Lane) -> RunSpec {
        let inputs = self.lane_inputs(lane);
        RunSpec {
            plant: inputs.plant.map(<[_]>::to_vec),
            faults: inputs.faults.to_vec(),
            policy: inputs.policy,
            noise: inputs.noise,
            thresholds: inputs.thresholds,
            ..self.template.clone()
        }
    }
}

/// A batch backend.
pub trait Backend: Sync {
    /// `"cpu"` or `"gpu"`.
    fn kind(&self) -> &'static str;
    /// The adapter or CPU description.
    fn adapter(&self) -> String;
    /// True on a software GPU adapter (lavapipe, llvmpipe): usually far
    /// slower than the CPU backend.
    fn software(&self) -> bool {
        false
    }
    /// Runs every lane; results in lane order.
    fn run_lanes(&self, cfg: &BatchConfig, lanes: &[Lane]) -> crate::Result<Vec<LaneMetrics>>;
    /// [`Backend::run_lanes`], adding to `done` the lanes finished as they
    /// finish (a backend that cannot tell adds them all at the end).
    fn run_lanes_counted(
        &self,
        cfg: &BatchConfig,
        lanes: &[Lane],
        done: &AtomicUsize,
    ) -> crate::Result<Vec<LaneMetrics>> {
        let m = self.run_lanes(cfg, lanes)?;
        done.fetch_add(lanes.len(), Ordering::Relaxed);
        Ok(m)
    }
    /// Whether `run_lanes` honours each lane's [`Lane::settings`]
    /// (thresholds and noise per lane). A backend that does not gets lanes
    /// without settings only.
    fn per_lane_settings(&self) -> bool {
        false
    }
    /// A good number of lanes per call (bounded memory, good occupancy).
    fn preferred_batch(&self) -> usize;
    /// Bytes moved per vehicle-step by the last `run_lanes` (CPU: the
    /// kernel's arrays a step reads and writes; GPU: device-memory traffic of
    /// the lane buffers per dispatch, spread over its steps); `None` where
    /// not known.
    fn bytes_per_vehicle_step(&self, _vehicles: usize) -> Option<f64> {
        None
    }
}

/// How often [`run_lanes_watched`] reports the lanes finished.
pub const WATCH_PERIOD: Duration = Duration::from_millis(200);

/// Runs `lanes` on `backend` on a scoped thread while the calling thread
/// reports progress: `tick(lanes finished)` about every [`WATCH_PERIOD`]
/// while the count grows (progress finer than a chunk, on the caller's
/// thread, so `tick` need not be `Send`). The result is `run_lanes`'s.
pub fn run_lanes_watched(
    backend: &dyn Backend,
    cfg: &BatchConfig,
    lanes: &[Lane],
    tick: &mut dyn FnMut(usize),
) -> crate::Result<Vec<LaneMetrics>> {
    let done = AtomicUsize::new(0);
    let (tx, rx) = mpsc::channel();
    std::thread::scope(|s| {
        let done = &done;
        s.spawn(move || {
            // the receiver waits for this message, or for the disconnect of a panic
            let _ = tx.send(backend.run_lanes_counted(cfg, lanes, done));
        });
        let mut reported = 0;
        loop {
            match rx.recv_timeout(WATCH_PERIOD) {
                Ok(r) => return r,
                Err(mpsc::RecvTimeoutError::Timeout) => {
                    let d = done.load(Ordering::Relaxed);
                    if d > reported {
                        reported = d;
                        tick(d);
                    }
                }
                Err(mpsc::RecvTimeoutError::Disconnected) => {
                    // the scope re-raises the backend thread's panic when it joins
                    return Err(crate::Error::Other("the backend thread panicked".into()));
                }
            }
        }
    })
}

/// What a user whose GPU backend is a software adapter (chosen only where
/// there is no hardware one) is told, naming the arguments as `names`
/// spells them: it is usually far slower than the CPU backend. `None` for a
/// hardware adapter and the CPU.
pub fn software_adapter_note(b: &dyn Backend, names: Names) -> Option<String> {
    b.software().then(|| {
        format!(
            "{}: no hardware adapter; using the software adapter {}, usually far slower than {}",
            names.arg("backend", "gpu"),
            b.adapter(),
            names.arg("backend", "cpu")
        )
    })
}

/// The machine's compute devices as `platoon devices --json` lists them:
/// every GPU adapter wgpu sees (kind "gpu", what the GPU backend chooses
/// from; none in a build without the `gpu` feature), then the CPU backend.
pub fn devices_json() -> crate::Result<Vec<serde_json::Value>> {
    let mut all = Vec::new();
    #[cfg(feature = "gpu")]
    for d in gpu::list_devices()? {
        let mut v =
            serde_json::to_value(&d).map_err(|e| crate::Error::json("listing the devices", e))?;
        v["kind"] = "gpu".into();
        all.push(v);
    }
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
    all.push(serde_json::json!({
        "kind": "cpu",
        "name": "cpu",
        "device_type": "Cpu",
        "backend": "cpu",
        "driver": format!("rayon, f32, {}", cpu::CpuKernel::detect().name()),
        "hardware": true,
        "threads": threads,
    }));
    Ok(all)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::atomic::AtomicBool;

    /// Finishes one lane, then waits until the watcher has seen it before
    /// finishing the rest: a deterministic in-flight count.
    struct Slow {
        seen: AtomicBool,
    }

    impl Backend for Slow {
        fn kind(&self) -> &'static str {
            "cpu"
        }
        fn adapter(&self) -> String {
            "slow".into()
        }
        fn run_lanes(&self, _: &BatchConfig, _: &[Lane]) -> crate::Result<Vec<LaneMetrics>> {
            unreachable!("the watcher calls run_lanes_counted")
        }
        fn run_lanes_counted(
            &self,
            _: &BatchConfig,
            lanes: &[Lane],
            done: &AtomicUsize,
        ) -> crate::Result<Vec<LaneMetrics>> {
            done.fetch_add(1, Ordering::Relaxed);
            while !self.seen.load(Ordering::SeqCst) {
                std::thread::sleep(Duration::from_millis(5));
            }
            done.fetch_add(lanes.len() - 1, Ordering::Relaxed);
            Err(crate::Error::Other(format!("{} lanes", lanes.len())))
        }
        fn preferred_batch(&self) -> usize {
            1
        }
    }

    #[test]
    fn the_watcher_reports_lanes_in_flight_and_returns_the_backends_result() {
        let cfg = BatchConfig {
            template: crate::sim::ScenarioSpec::seed(crate::sim::ScenarioName::Normal).run,
            seed: 1,
            noise_std: (0.0, 0.0),
            track_false_alarm_scale: false,
            roc_scales: Vec::new(),
        };
        let draws = [RunDraw {
            run: 0,
            plant: Vec::new(),
            faults: Vec::new(),
        }];
        let lanes = Lane::of_runs(&draws, &[Policy::Paper, Policy::None]);
        assert_eq!(lanes.len(), 3);
        let b = Slow {
            seen: AtomicBool::new(false),
        };
        let mut ticks = Vec::new();
        let r = run_lanes_watched(&b, &cfg, &lanes, &mut |d| {
            ticks.push(d);
            b.seen.store(true, Ordering::SeqCst);
        });
        // the one lane finished before the backend waited, then the
        // backend's own result (here its error)
        assert_eq!(ticks, vec![1]);
        assert!(matches!(r, Err(crate::Error::Other(m)) if m == "3 lanes"));
    }
}
