//! The seed paper's scenarios (docs/model.md, "The seed's scenarios") and the single-platoon
//! runner that records full time series.

use super::energy::EnergyAudit;
use super::platoon_sim::{PlatoonSim, RunSpec};
use super::supervisor::{Detection, Monitor, Reconfiguration};
use crate::faults::Fault;
use crate::fdi::Thresholds;
use crate::mission::{Margins, MissionCriteria, MissionRecord, Outcome};
use crate::model::platoon::LeadProfile;
use crate::model::traffic::Traffic;
use crate::model::Params;
use crate::reconfig::{Policy, VehicleConfig};
use crate::rng::RngReal;
use crate::{Error, Invalid, Names, Result};

/// The seed's runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ScenarioName {
    /// Four vehicles, straight road, no fault.
    Normal,
    /// Leader's front-left voltage 60 V -> 25 V at 10 s, no reconfiguration.
    Faulty,
    /// The same fault with the paper's strategy (Case I).
    Reconfigured,
    /// The leader cruises 55 s, then its voltage goes to 0.
    Stop,
}

impl ScenarioName {
    pub const ALL: [ScenarioName; 4] = [
        ScenarioName::Normal,
        ScenarioName::Faulty,
        ScenarioName::Reconfigured,
        ScenarioName::Stop,
    ];

    pub fn name(self) -> &'static str {
        match self {
            ScenarioName::Normal => "normal",
            ScenarioName::Faulty => "faulty",
            ScenarioName::Reconfigured => "reconfigured",
            ScenarioName::Stop => "stop",
        }
    }

    pub fn parse(s: &str) -> Result<Self> {
        ScenarioName::ALL
            .into_iter()
            .find(|n| n.name() == s)
            .ok_or_else(|| {
                Error::usage(format!(
                    "unknown scenario '{s}': expected one of normal, faulty, reconfigured, stop"
                ))
            })
    }
}

/// Default integration step [s] (see `docs/parameters.md` for its justification).
pub const DEFAULT_DT: f64 = 1e-3;
/// Default diagnosis period [s].
pub const DEFAULT_DIAG_PERIOD: f64 = 0.01;
/// Default horizon of the normal, faulty and reconfigured runs [s].
pub const DEFAULT_DURATION: f64 = 60.0;
/// Default horizon of the stop run [s].
pub const DEFAULT_STOP_DURATION: f64 = 90.0;
/// When the leader stops in the stop scenario [s].
pub const STOP_TIME: f64 = 55.0;
/// Most integration steps of one run (a scenario, a campaign lane, a bench
/// platoon): 2.8 h of simulated time at the default step. Step counts travel
/// as `u32` to the GPU kernel and stay exact in `f32` (below 2^24).
pub const MAX_STEPS: u64 = 10_000_000;
/// Most memory a scenario's recorded time series may take [bytes] (1 GiB;
/// the CSV file is larger still).
pub const MAX_TIMESERIES_BYTES: u64 = 1 << 30;

/// The step count of a horizon `duration` at step `dt` (both positive and
/// finite): a whole number of steps, at least one, at most [`MAX_STEPS`].
/// The message says what is wrong, without naming the key or flag (the
/// [`Invalid`]'s key is empty: its caller names it).
pub fn horizon_steps(duration: f64, dt: f64) -> std::result::Result<u64, Invalid> {
    let invalid = |m: String| Invalid::new("", m);
    let n = duration / dt;
    if !(n.is_finite() && n <= MAX_STEPS as f64 + 0.5) {
        return Err(invalid(format!(
            "{duration} s at a step of {dt} s is {n:.3e} steps, above the limit of {MAX_STEPS} \
             steps per run (at this step: at most {} s)",
            MAX_STEPS as f64 * dt
        )));
    }
    let k = super::platoon_sim::steps_of(duration, dt);
    if n < 1.0 - 1e-6 {
        return Err(invalid(format!(
            "{duration} s is shorter than one step of {dt} s"
        )));
    }
    if (n - k).abs() > 1e-6 {
        return Err(invalid(format!(
            "{duration} s is not a whole number of steps of {dt} s ({n} steps)"
        )));
    }
    Ok(k as u64)
}

/// A scenario: the run plus the mission criteria and output sampling.
#[derive(Debug, Clone)]
pub struct ScenarioSpec {
    pub name: ScenarioName,
    pub run: RunSpec,
    pub criteria: MissionCriteria,
    /// Time between rows of `timeseries.csv` [s]; a multiple of the diagnosis period.
    pub output_period: f64,
}

impl ScenarioSpec {
    /// The seed's scenario with the documented defaults.
    pub fn seed(name: ScenarioName) -> Self {
        let params = Params::default();
        let u = params.platoon.u_lead;
        let (faults, policy, lead, duration) = match name {
            ScenarioName::Normal => (
                vec![],
                Policy::Paper,
                LeadProfile::constant(u),
                DEFAULT_DURATION,
            ),
            ScenarioName::Faulty => (
                vec![Fault::paper()],
                Policy::None,
                LeadProfile::constant(u),
                DEFAULT_DURATION,
            ),
            ScenarioName::Reconfigured => (
                vec![Fault::paper()],
                Policy::Paper,
                LeadProfile::constant(u),
                DEFAULT_DURATION,
            ),
            ScenarioName::Stop => (
                vec![],
                Policy::Paper,
                LeadProfile::steps(&[(0.0, u), (STOP_TIME, 0.0)]).expect("valid profile"),
                DEFAULT_STOP_DURATION,
            ),
        };
        ScenarioSpec {
            name,
            run: RunSpec {
                params,
                plant: None,
                dt: DEFAULT_DT,
                diag_period: DEFAULT_DIAG_PERIOD,
                duration,
                thresholds: Thresholds::default(),
                policy,
                lead,
                faults,
                noise: None,
                lateral: None,
                string_from: 0.0,
            },
            criteria: MissionCriteria::default(),
            output_period: DEFAULT_DIAG_PERIOD,
        }
    }

    /// Checks the numbers a user can set; errors are usage errors (exit code
    /// 2) naming the CLI's flags.
    pub fn validate(&self) -> Result<()> {
        self.validate_named(Names::CLI)
    }

    /// [`ScenarioSpec::validate`], the messages naming the arguments as the
    /// front end spells them.
    pub fn validate_named(&self, names: Names) -> Result<()> {
        let (dt, duration) = (names.flag("dt"), names.flag("duration"));
        let r = &self.run;
        if !(r.dt.is_finite() && r.dt > 0.0) {
            return Err(Error::usage(format!(
                "{dt} must be a positive number of seconds, got {}",
                r.dt
            )));
        }
        if !(r.duration.is_finite() && r.duration > 0.0) {
            return Err(Error::usage(format!(
                "{duration} must be a positive number of seconds, got {}",
                r.duration
            )));
        }
        if r.duration < r.dt {
            return Err(Error::usage(format!(
                "{} s is shorter than one step ({} s)",
                names.arg("duration", r.duration),
                names.arg("dt", r.dt)
            )));
        }
        // the recorded time series first: its size is what a user can act on
        let bytes = self.timeseries_bytes();
        if bytes > MAX_TIMESERIES_BYTES as f64 {
            let per_s = bytes / r.duration;
            return Err(Error::usage(format!(
                "{} s: the time series would take {} in memory ({:.3e} rows of {} \
                 columns, one per {} s), above the limit of {}; at most about {:.0} s can be \
                 recorded",
                names.arg("duration", r.duration),
                human_bytes(bytes),
                (r.duration / self.output_period).floor() + 1.0,
                columns(r.params.platoon.vehicles).len(),
                self.output_period,
                human_bytes(MAX_TIMESERIES_BYTES as f64),
                (MAX_TIMESERIES_BYTES as f64 / per_s).min(MAX_STEPS as f64 * r.dt)
            )));
        }
        horizon_steps(r.duration, r.dt).map_err(|m| {
            Error::usage(format!(
                "{} s / {} s: {m}",
                names.arg("duration", r.duration),
                names.arg("dt", r.dt)
            ))
        })?;
        if !(r.diag_period.is_finite() && r.diag_period >= r.dt) {
            return Err(Error::usage(format!(
                "the diagnosis period ({} s) must be at least one step ({} s)",
                r.diag_period, r.dt
            )));
        }
        r.params.validate().map_err(|e| Error::usage(e.message))?;
        super::step_check::check_step(r)
            .map_err(|e| Error::usage(names.arg("dt", e.explain(r.dt))))?;
        Ok(())
    }

    /// Bytes the recorded time series takes in memory (rows of `f64`s, each
    /// row a `Vec`), from the horizon alone (no allocation).
    pub fn timeseries_bytes(&self) -> f64 {
        let r = &self.run;
        let out_every = (self.output_period / r.dt).round().max(1.0);
        let rows = (r.duration / (out_every * r.dt)).floor() + 1.0;
        let cols = columns(r.params.platoon.vehicles).len() as f64;
        rows * (cols * 8.0 + std::mem::size_of::<Vec<f64>>() as f64)
    }

    /// The same platoon without faults, sensor noise or reconfiguration
    /// (policy `none`): the reference for the progress ratio. It runs no
    /// policy, so a false alarm of the run cannot shorten its reference.
    pub fn fault_free(&self) -> ScenarioSpec {
        let mut s = self.clone();
        s.run.faults.clear();
        s.run.noise = None;
        s.run.policy = Policy::None;
        s
    }
}

/// Full time series of a run: one row per output sample.
#[derive(Debug, Clone)]
pub struct TimeSeries {
    pub columns: Vec<String>,
    /// Values by row; `NaN` where a value is undefined (written as an empty cell).
    pub rows: Vec<Vec<f64>>,
}

impl TimeSeries {
    pub fn column(&self, name: &str) -> Option<Vec<f64>> {
        let c = self.columns.iter().position(|n| n == name)?;
        Some(self.rows.iter().map(|r| r[c]).collect())
    }
}

/// Everything a scenario run produced.
#[derive(Debug, Clone)]
pub struct ScenarioResult {
    pub name: ScenarioName,
    pub precision: &'static str,
    pub spec: ScenarioSpec,
    pub timeseries: TimeSeries,
    pub final_x: Vec<f64>,
    pub detections: Vec<Detection>,
    pub declarations: Vec<Detection>,
    pub reconfigurations: Vec<Reconfiguration>,
    pub monitor: Monitor,
    pub mission: MissionRecord,
    pub outcome: Outcome,
    /// How close the run came to each failure.
    pub margins: Margins,
    /// What the string monitors saw of each vehicle, and its figures.
    pub string: Vec<crate::mission::VehicleString>,
    pub string_metrics: crate::mission::StringMetrics,
    /// Distance the final leader's vehicle travelled in the fault-free
    /// twin [m] (the progress ratio's reference).
    pub reference_distance: f64,
    pub energy: Option<EnergyAudit>,
    /// Largest `|r1|`, `|r2|` over the judged samples: every diagnosed
    /// wheel (not freed, vehicle not removed) at every sample whose window
    /// is not across a command jump (`fdi::JUMP_MASK_V`).
    pub max_residual: [f64; 2],
}

/// `1.5 GiB`, `2.4 PB`: a size for messages.
fn human_bytes(b: f64) -> String {
    if b >= 1e15 {
        format!("{:.1} PB", b / 1e15)
    } else if b >= 1e12 {
        format!("{:.1} TB", b / 1e12)
    } else if b >= (1u64 << 30) as f64 {
        format!("{:.1} GiB", b / (1u64 << 30) as f64)
    } else {
        format!("{:.1} MiB", b / (1u64 << 20) as f64)
    }
}

/// The columns of `timeseries.csv` for `n` vehicles (the FMU's outputs too).
pub fn columns(n: usize) -> Vec<String> {
    let mut c = vec!["t".to_string()];
    for v in 1..=n {
        for q in [
            "X",
            "Y",
            "theta",
            "vx",
            "vy",
            "yaw_rate",
            "in_platoon",
            "in_lane",
            "predecessor",
        ] {
            c.push(format!("veh{v}.{q}"));
        }
        for j in 1..=4 {
            for q in ["U", "i", "w", "r1", "r2"] {
                c.push(format!("veh{v}.wheel{j}.{q}"));
            }
        }
    }
    for v in 1..n {
        c.push(format!("gap{v}"));
    }
    for q in ["traffic.density", "traffic.mean_speed", "traffic.flow"] {
        c.push(q.to_string());
    }
    c
}

/// One row of `timeseries.csv` ([`columns`]) from the current state.
pub fn row<R: RngReal>(sim: &PlatoonSim<R>, out: &mut Vec<f64>) {
    use crate::model::vehicle::{I0, W0};
    out.clear();
    out.push(sim.time());
    let n = sim.vehicles();
    for v in 0..n {
        let (vx, vy, r, th) = sim.body(v);
        // the vehicle it follows (1-based), 0 on the leader's profile,
        // undefined once removed
        let pred = match (sim.in_platoon(v), sim.predecessor(v)) {
            (false, _) => f64::NAN,
            (true, None) => 0.0,
            (true, Some(p)) => (p + 1) as f64,
        };
        out.extend([
            sim.x(v),
            sim.y(v),
            th,
            vx,
            vy,
            r,
            sim.in_platoon(v) as u8 as f64,
            sim.in_lane(v) as u8 as f64,
            pred,
        ]);
        let s = sim.state(v);
        for j in 0..4 {
            let (r1, r2) = sim.residual(v, j);
            out.extend([
                sim.applied_voltage(v, j),
                s[I0 + j].f64(),
                s[W0 + j].f64(),
                r1,
                r2,
            ]);
        }
    }
    // gap{v}: the gap vehicle v + 1 keeps, to the vehicle it follows
    // (vehicle v unless one between them was removed or left the lane);
    // undefined while it drives on the leader's profile or once removed
    for v in 1..n {
        out.push(match sim.predecessor(v) {
            Some(p) => sim.x(p) - sim.x(v),
            None => f64::NAN,
        });
    }
    // the vehicles on the road: members in the lane
    let t = Traffic::from_members(
        sim.members()
            .filter(|&v| sim.in_lane(v))
            .map(|v| (sim.x(v), sim.xdot(v))),
    );
    let nan = f64::NAN;
    out.extend([
        t.density_per_km().unwrap_or(nan),
        t.mean_speed.unwrap_or(nan),
        t.flow_per_hour().unwrap_or(nan),
    ]);
}

/// Distance the leader of a run travels (no recording): the fault-free
/// twin's leader (the progress ratio's reference where no vehicle is
/// removed; [`vehicle_distances`] has every vehicle's).
pub fn leader_distance<R: RngReal>(spec: &RunSpec) -> f64 {
    let mut sim = PlatoonSim::<R>::new(spec);
    for _ in 0..spec.total_steps() {
        sim.step();
    }
    match sim.leader() {
        Some(l) => sim.x(l) - sim.x_start(l),
        None => 0.0,
    }
}

/// Distance each vehicle of a run travels in `X` (no recording), by
/// vehicle: the progress reference (of the fault-free twin).
pub fn vehicle_distances<R: RngReal>(spec: &RunSpec) -> Vec<f64> {
    let mut sim = PlatoonSim::<R>::new(spec);
    for _ in 0..spec.total_steps() {
        sim.step();
    }
    (0..sim.vehicles())
        .map(|v| sim.x(v) - sim.x_start(v))
        .collect()
}

/// Runs a scenario in precision `R`, recording every output sample.
pub fn run_scenario<R: RngReal>(spec: &ScenarioSpec) -> Result<ScenarioResult> {
    spec.validate()?;
    // the fault-free twin of a run without faults, noise and policy is the run itself
    let is_own_twin =
        spec.run.faults.is_empty() && spec.run.noise.is_none() && spec.run.policy == Policy::None;
    let twin = (!is_own_twin).then(|| vehicle_distances::<R>(&spec.fault_free().run));
    Ok(record::<R>(spec, twin.as_deref(), true).0)
}

/// Runs `spec.run` in precision `R` without checking it, recording every
/// output sample, and returns the result with the final simulation (whose
/// supervisor a campaign replay reads). `twin`: the fault-free twin's
/// distance of every vehicle, whose entry of the final leader is the
/// progress ratio's reference (`None`: the run is its own twin).
/// The energy audit only reads the state: the steps are the same without it.
pub fn record<R: RngReal>(
    spec: &ScenarioSpec,
    twin: Option<&[f64]>,
    energy_audit: bool,
) -> (ScenarioResult, PlatoonSim<R>) {
    record_controlled(spec, twin, energy_audit, |_| true)
}

/// [`record`] with `control` called before every step (the runtime
/// control of the live mode: `PlatoonSim::set_lead_voltage`,
/// `inject_fault`, ...); the run ends early where it returns false.
pub fn record_controlled<R: RngReal>(
    spec: &ScenarioSpec,
    twin: Option<&[f64]>,
    energy_audit: bool,
    mut control: impl FnMut(&mut PlatoonSim<R>) -> bool,
) -> (ScenarioResult, PlatoonSim<R>) {
    let run = &spec.run;
    let mut sim = PlatoonSim::<R>::new(run);
    if energy_audit {
        sim.enable_energy_audit();
    }
    let n = sim.vehicles();
    let out_every = ((spec.output_period / run.dt).round() as u64).max(1);
    let total = run.total_steps();
    let mut ts = TimeSeries {
        columns: columns(n),
        rows: Vec::with_capacity((total / out_every + 1) as usize),
    };
    let mut buf = Vec::with_capacity(ts.columns.len());
    row(&sim, &mut buf);
    ts.rows.push(buf.clone());
    let mut max_residual = [0.0f64; 2];
    // the configuration the diagnoser masks a sample's residuals with: the one
    // before the step, since a wheel freed at a sample was unmasked there
    let mut masks: Vec<VehicleConfig> = (0..n).map(|v| sim.config(v)).collect();
    for _ in 0..total {
        for (v, m) in masks.iter_mut().enumerate() {
            *m = sim.config(v);
        }
        if !control(&mut sim) {
            break;
        }
        sim.step();
        if sim.diverged() {
            break;
        }
        if sim.is_diagnosis_sample() {
            for (v, cfg) in masks.iter().enumerate() {
                // judged: the vehicle diagnosed, its window not across a
                // command jump
                if cfg.removed || sim.window_masked(v) {
                    continue;
                }
                for j in 0..4 {
                    if !cfg.freed.contains(j) {
                        let (r1, r2) = sim.residual(v, j);
                        max_residual[0] = max_residual[0].max(r1.abs());
                        max_residual[1] = max_residual[1].max(r2.abs());
                    }
                }
            }
        }
        if sim.step_count().is_multiple_of(out_every) {
            row(&sim, &mut buf);
            ts.rows.push(buf.clone());
        }
    }
    // like for like: the final leader against the same vehicle of the twin
    // (without a leader, the twin's leader: the ratio is 0 either way)
    let own = |v: usize| sim.x(v) - sim.x_start(v);
    let leader = sim.leader().unwrap_or(0);
    let reference_distance = match twin {
        Some(d) => d.get(leader).copied().unwrap_or(f64::NAN),
        None if sim.leader().is_some() => own(leader),
        None => 0.0,
    };
    let mission = sim.mission_record(reference_distance);
    let result = ScenarioResult {
        name: spec.name,
        precision: R::NAME,
        spec: spec.clone(),
        timeseries: ts,
        final_x: (0..n).map(|v| sim.x(v)).collect(),
        detections: sim.supervisor().detections.clone(),
        declarations: sim.supervisor().declarations.clone(),
        reconfigurations: sim.supervisor().reconfigurations.clone(),
        monitor: sim.supervisor().monitor,
        outcome: mission.classify(&spec.criteria),
        margins: Margins::new(
            sim.supervisor().monitor.min_separation,
            sim.supervisor().monitor.max_abs_y,
            mission.progress_ratio,
            &spec.run.params.geometry(),
            &spec.criteria,
        ),
        string: sim.string(),
        string_metrics: crate::mission::StringMetrics::of(&sim.string()),
        mission,
        reference_distance,
        energy: sim.energy_audit(),
        max_residual,
    };
    (result, sim)
}
