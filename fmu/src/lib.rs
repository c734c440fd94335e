//! The platoon as an FMI 2.0 co-simulation FMU: the `fmi2*` C functions
//! (declared here by hand from the FMI 2.0 standard) over the project's
//! own [`PlatoonSim<f64>`], its diagnoser and reconfiguration policies.
//!
//! The variables are `platoon::fmu::variables` (the table
//! `modelDescription.xml` is written from); the instance reads the export's
//! `resources/platoon.json` to know the platoon's size and checks the GUID
//! against the description it regenerates. Each instance owns its whole
//! state (nothing static): instances in one process share nothing. Every
//! entry point checks its pointers and catches panics, answering `fmi2Error`
//! with a message through the importer's logger: a wrong call never brings
//! the importer down.

use platoon::fmu::{
    component_from_id, policy_from_id, sensor_mode_from_id, variables, Causality, FmuConfig, Kind,
    Start, VarType, Variable, CONFIG_FILE, MODEL_PARAMS, STEP_TOLERANCE,
};
use platoon::model::platoon::LeadProfile;
use platoon::sim::scenario::{row, ScenarioName, ScenarioSpec};
use platoon::sim::PlatoonSim;
use std::ffi::{c_char, c_int, c_uint, c_void, CStr, CString};
use std::panic::{catch_unwind, AssertUnwindSafe};

pub type Fmi2Component = *mut c_void;
pub type Fmi2Status = c_int;
pub type Fmi2Boolean = c_int;
pub type Fmi2Vr = c_uint;

pub const FMI2_OK: Fmi2Status = 0;
pub const FMI2_WARNING: Fmi2Status = 1;
pub const FMI2_DISCARD: Fmi2Status = 2;
pub const FMI2_ERROR: Fmi2Status = 3;
pub const FMI2_FATAL: Fmi2Status = 4;
/// `fmi2Type`: `fmi2ModelExchange` 0, `fmi2CoSimulation` 1.
pub const FMI2_CO_SIMULATION: c_int = 1;
/// `fmi2StatusKind` values.
pub const FMI2_DO_STEP_STATUS: c_int = 0;
pub const FMI2_PENDING_STATUS: c_int = 1;
pub const FMI2_LAST_SUCCESSFUL_TIME: c_int = 2;
pub const FMI2_TERMINATED: c_int = 3;

/// `fmi2CallbackLogger`: a C variadic function; called with the message
/// itself as the format (every `%` doubled) and no further argument, so
/// that loggers that do not format (ctypes, FMPy) read it as it is.
pub type Logger = unsafe extern "C" fn(
    env: *mut c_void,
    instance: *const c_char,
    status: Fmi2Status,
    category: *const c_char,
    message: *const c_char,
    ...
);

/// `fmi2CallbackFunctions`.
#[repr(C)]
pub struct CallbackFunctions {
    pub logger: Option<Logger>,
    pub allocate_memory: Option<unsafe extern "C" fn(usize, usize) -> *mut c_void>,
    pub free_memory: Option<unsafe extern "C" fn(*mut c_void)>,
    pub step_finished: Option<unsafe extern "C" fn(*mut c_void, Fmi2Status)>,
    pub component_environment: *mut c_void,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Mode {
    Instantiated,
    Initialization,
    StepComplete,
    Terminated,
}

/// One FMU instance.
pub struct Instance {
    name: CString,
    logger: Option<Logger>,
    env: *mut c_void,
    logging_on: bool,
    vars: Vec<Variable>,
    cfg: FmuConfig,
    /// Current values of the parameters and inputs (`None` for outputs), by `vr - 1`.
    values: Vec<Option<Start>>,
    mode: Mode,
    start_time: f64,
    /// `fmi2SetupExperiment`'s stopTime where defined: no step may end
    /// past it (beyond half a step `dt`).
    stop_time: Option<f64>,
    sim: Option<PlatoonSim<f64>>,
    /// What the simulation was last told: the leader voltage and, per
    /// vehicle and wheel, the fault (component id, mode id, magnitude).
    applied_lead: f64,
    applied_faults: Vec<Option<(i32, i32, f64)>>,
    /// The outputs as of the current time: a `timeseries.csv` row.
    row: Vec<f64>,
}

type Res<T> = Result<T, String>;

impl Instance {
    fn new(name: CString, cb: &CallbackFunctions, logging_on: bool, cfg: FmuConfig) -> Self {
        let vars = variables(&cfg);
        let values = vars
            .iter()
            .map(|v| {
                (v.causality != Causality::Output)
                    .then_some(v.start)
                    .flatten()
            })
            .collect();
        Instance {
            name,
            logger: cb.logger,
            env: cb.component_environment,
            logging_on,
            vars,
            cfg,
            values,
            mode: Mode::Instantiated,
            start_time: 0.0,
            stop_time: None,
            sim: None,
            applied_lead: f64::NAN,
            applied_faults: vec![None; cfg.vehicles * 4],
            row: Vec::new(),
        }
    }

    fn log(&self, status: Fmi2Status, category: &str, message: &str) {
        let Some(logger) = self.logger else { return };
        let msg = CString::new(message.replace('\0', " ").replace('%', "%%")).unwrap_or_default();
        let cat = CString::new(category).unwrap_or_default();
        // SAFETY: the importer's logger, with valid C strings.
        unsafe {
            logger(
                self.env,
                self.name.as_ptr(),
                status,
                cat.as_ptr(),
                msg.as_ptr(),
            )
        };
    }

    fn var(&self, vr: Fmi2Vr) -> Res<&Variable> {
        (vr as usize)
            .checked_sub(1)
            .and_then(|i| self.vars.get(i))
            .ok_or_else(|| format!("unknown value reference {vr}"))
    }

    fn real_value(&self, i: usize) -> f64 {
        match self.values[i] {
            Some(Start::Real(x)) => x,
            _ => f64::NAN,
        }
    }
    fn int_value(&self, i: usize) -> i32 {
        match self.values[i] {
            Some(Start::Integer(x)) => x,
            _ => 0,
        }
    }
    fn bool_value(&self, i: usize) -> bool {
        matches!(self.values[i], Some(Start::Boolean(true)))
    }

    /// The run the parameters describe, checked.
    fn spec(&self) -> Res<ScenarioSpec> {
        let mut s = ScenarioSpec::seed(ScenarioName::Normal);
        let n = self.cfg.vehicles;
        s.run.params.platoon.vehicles = n;
        s.run.params.platoon.initial_gaps = vec![0.0; n - 1];
        for (i, v) in self.vars.iter().enumerate() {
            let r = &mut s.run;
            match v.kind {
                Kind::Dt => r.dt = self.real_value(i),
                Kind::DiagPeriod => r.diag_period = self.real_value(i),
                Kind::ThresholdR1 => r.thresholds.r1 = self.real_value(i),
                Kind::ThresholdR2 => r.thresholds.r2 = self.real_value(i),
                Kind::Debounce => {
                    let d = self.int_value(i);
                    r.thresholds.debounce = u32::try_from(d)
                        .ok()
                        .filter(|&d| d >= 1)
                        .ok_or_else(|| format!("{}: expected at least 1, got {d}", v.name))?;
                }
                Kind::Policy => {
                    let p = self.int_value(i);
                    r.policy = u32::try_from(p)
                        .ok()
                        .and_then(policy_from_id)
                        .ok_or_else(|| {
                            format!("{}: unknown policy {p} (see its description)", v.name)
                        })?;
                }
                Kind::Model(m) => *(MODEL_PARAMS[m].get)(&mut r.params) = self.real_value(i),
                Kind::InitialGap(g) => r.params.platoon.initial_gaps[g] = self.real_value(i),
                Kind::LeadVoltage => r.lead = LeadProfile::constant(self.real_value(i)),
                _ => {}
            }
        }
        for (name, x) in [("dt", s.run.dt), ("diag_period", s.run.diag_period)] {
            if !(x.is_finite() && x > 0.0) {
                return Err(format!(
                    "{name}: expected a positive number of seconds, got {x}"
                ));
            }
        }
        // the checks of `platoon scenario` (parameters, step stability), over a
        // nominal horizon: the FMU runs as long as it is stepped
        s.run.duration = s.run.dt.max(1.0);
        s.output_period = s.run.diag_period;
        s.validate().map_err(|e| format!("parameters: {e}"))?;
        Ok(s)
    }

    /// The simulation at the current parameters, built if need be.
    fn ensure_sim(&mut self) -> Res<()> {
        if self.sim.is_some() {
            return Ok(());
        }
        let spec = self.spec()?;
        let sim = PlatoonSim::<f64>::new(&spec.run);
        self.applied_lead = spec.run.lead.voltage(0.0);
        self.applied_faults = vec![None; self.cfg.vehicles * 4];
        self.sim = Some(sim);
        self.refresh_outputs();
        Ok(())
    }

    fn refresh_outputs(&mut self) {
        if let Some(sim) = &self.sim {
            row(sim, &mut self.row);
        }
    }

    fn dt(&self) -> f64 {
        self.vars
            .iter()
            .position(|v| v.kind == Kind::Dt)
            .map(|i| self.real_value(i))
            .unwrap_or(f64::NAN)
    }

    fn now(&self) -> f64 {
        let k = self.sim.as_ref().map_or(0, |s| s.step_count());
        self.start_time + k as f64 * self.dt()
    }

    /// Tells the simulation the inputs that changed since it was last told.
    fn apply_inputs(&mut self) -> Res<()> {
        let mut lead = None;
        let mut wanted: Vec<Option<(i32, i32, f64)>> = vec![None; self.cfg.vehicles * 4];
        for (i, v) in self.vars.iter().enumerate() {
            match v.kind {
                Kind::LeadVoltage => lead = Some(self.real_value(i)),
                Kind::FaultOn(veh, j) if self.bool_value(i) => {
                    let w = format!("veh{}.wheel{}.", veh + 1, j + 1);
                    let find = |suffix: &str| {
                        self.vars
                            .iter()
                            .position(|x| x.name == format!("{w}{suffix}"))
                            .expect("every wheel has its fault inputs")
                    };
                    wanted[veh * 4 + j] = Some((
                        self.int_value(find("fault_component")),
                        self.int_value(find("fault_mode")),
                        self.real_value(find("fault_magnitude")),
                    ));
                }
                _ => {}
            }
        }
        let sim = self.sim.as_mut().expect("the simulation exists");
        if let Some(u) = lead {
            if u.to_bits() != self.applied_lead.to_bits() {
                sim.set_lead_voltage(u)
                    .map_err(|e| format!("leader.U_cmd: {e}"))?;
                self.applied_lead = u;
            }
        }
        for (k, w) in wanted.into_iter().enumerate() {
            let had = self.applied_faults[k];
            let same = match (had, w) {
                (Some(a), Some(b)) => a.0 == b.0 && a.1 == b.1 && a.2.to_bits() == b.2.to_bits(),
                (None, None) => true,
                _ => false,
            };
            if same {
                continue;
            }
            let (veh, j) = (k / 4, k % 4);
            let name = format!("veh{}.wheel{}", veh + 1, j + 1);
            if let Some((c, m, d)) = w {
                let comp = component_from_id(c).ok_or_else(|| {
                    format!("{name}.fault_component: unknown component {c} (1 to 9, see its description)")
                })?;
                let mode = sensor_mode_from_id(m).ok_or_else(|| {
                    format!("{name}.fault_mode: unknown mode {m} (0 bias, 1 gain, 2 stuck)")
                })?;
                if had.is_some() {
                    sim.clear_fault(veh, j)
                        .map_err(|e| format!("{name}: {e}"))?;
                }
                sim.inject_fault(veh, j, comp, mode, d)
                    .map_err(|e| format!("{name}.fault_magnitude: {e}"))?;
            } else {
                sim.clear_fault(veh, j)
                    .map_err(|e| format!("{name}: {e}"))?;
            }
            self.applied_faults[k] = w;
        }
        Ok(())
    }

    fn do_step(&mut self, t: f64, h: f64) -> Res<()> {
        if self.mode != Mode::StepComplete {
            return Err(format!(
                "fmi2DoStep called in {:?} mode: it needs fmi2ExitInitializationMode first (and no fmi2Terminate)",
                self.mode
            ));
        }
        let dt = self.dt();
        let now = self.now();
        if !(t.is_finite() && (t - now).abs() <= STEP_TOLERANCE * dt + 1e-12 * now.abs()) {
            return Err(format!(
                "currentCommunicationPoint {t} s is not the FMU's time {now} s"
            ));
        }
        if !(h.is_finite() && h > 0.0) {
            return Err(format!(
                "communicationStepSize {h} s: expected a positive whole number of steps of dt = {dt} s"
            ));
        }
        let n = h / dt;
        let k = n.round();
        if k < 1.0 || (n - k).abs() > STEP_TOLERANCE {
            return Err(format!(
                "communicationStepSize {h} s is not a whole number of steps of dt = {dt} s ({n} steps; tolerance {STEP_TOLERANCE} of a step)"
            ));
        }
        if let Some(stop) = self.stop_time {
            let end = now + k * dt;
            if end > stop + 0.5 * dt {
                return Err(format!(
                    "a step from {now} s by {h} s ends at {end} s, past the experiment's stopTime {stop} s"
                ));
            }
        }
        self.apply_inputs()?;
        let sim = self.sim.as_mut().expect("the simulation exists");
        for _ in 0..k as u64 {
            sim.step();
            if sim.diverged() {
                break;
            }
        }
        let diverged = sim.diverged();
        self.refresh_outputs();
        if diverged {
            return Err(format!("the simulation diverged by t = {} s", self.now()));
        }
        Ok(())
    }

    fn get_real(&mut self, vr: Fmi2Vr) -> Res<f64> {
        let i = self.index(vr, VarType::Real)?;
        match self.vars[i].kind {
            Kind::Column(c) => {
                self.ensure_sim()?;
                Ok(self.row[c])
            }
            _ => Ok(self.real_value(i)),
        }
    }

    fn get_integer(&mut self, vr: Fmi2Vr) -> Res<i32> {
        let i = self.index(vr, VarType::Integer)?;
        Ok(self.int_value(i))
    }

    fn get_boolean(&mut self, vr: Fmi2Vr) -> Res<bool> {
        let i = self.index(vr, VarType::Boolean)?;
        let kind = self.vars[i].kind;
        if self.vars[i].causality != Causality::Output {
            return Ok(self.bool_value(i));
        }
        self.ensure_sim()?;
        let sim = self.sim.as_ref().expect("built");
        Ok(match kind {
            Kind::Column(c) => self.row[c] != 0.0,
            Kind::Declared(v, j) => sim.declared_at(v, j).is_some(),
            Kind::Collision => sim.supervisor().monitor.collision.is_some(),
            Kind::LaneDeparture => sim.supervisor().monitor.lane_departure.is_some(),
            _ => false,
        })
    }

    fn index(&self, vr: Fmi2Vr, ty: VarType) -> Res<usize> {
        let v = self.var(vr)?;
        if v.ty != ty {
            return Err(format!(
                "value reference {vr} ({}) is a {:?} variable, not {ty:?}",
                v.name, v.ty
            ));
        }
        Ok(vr as usize - 1)
    }

    /// Sets variable `vr` (of type `ty`) to `x`, where the FMI allows it now.
    fn set(&mut self, vr: Fmi2Vr, ty: VarType, x: Start) -> Res<()> {
        let i = self.index(vr, ty)?;
        let v = &self.vars[i];
        match v.causality {
            Causality::Output => return Err(format!("{} is an output: it cannot be set", v.name)),
            Causality::Parameter => {
                if !matches!(self.mode, Mode::Instantiated | Mode::Initialization) {
                    return Err(format!(
                        "{} is a fixed parameter: it can be set only before fmi2ExitInitializationMode",
                        v.name
                    ));
                }
                self.sim = None;
            }
            Causality::Input => {
                if self.mode == Mode::Terminated {
                    return Err(format!("{}: the instance is terminated", v.name));
                }
                if let Start::Real(r) = x {
                    if !r.is_finite() {
                        return Err(format!("{}: expected a finite number, got {r}", v.name));
                    }
                }
            }
        }
        self.values[i] = Some(x);
        Ok(())
    }
}

/// Runs `f` on the instance behind `c`, turning an error or a panic into
/// `fmi2Error` with a logged message.
fn with(c: Fmi2Component, what: &str, f: impl FnOnce(&mut Instance) -> Res<()>) -> Fmi2Status {
    if c.is_null() {
        return FMI2_ERROR;
    }
    // SAFETY: a component this library made (fmi2Instantiate) and not freed.
    let inst = unsafe { &mut *(c as *mut Instance) };
    let r = catch_unwind(AssertUnwindSafe(|| f(inst)));
    match r {
        Ok(Ok(())) => FMI2_OK,
        Ok(Err(m)) => {
            inst.log(FMI2_ERROR, "logStatusError", &format!("{what}: {m}"));
            FMI2_ERROR
        }
        Err(p) => {
            let m = p
                .downcast_ref::<String>()
                .cloned()
                .or_else(|| p.downcast_ref::<&str>().map(|s| s.to_string()))
                .unwrap_or_default();
            inst.log(
                FMI2_ERROR,
                "logStatusError",
                &format!("{what}: internal error: {m}"),
            );
            FMI2_ERROR
        }
    }
}

/// `n` items at `p` as a slice (empty for `n = 0`; an error for a null `p`).
unsafe fn slice<'a, T>(p: *const T, n: usize, what: &str) -> Res<&'a [T]> {
    if n == 0 {
        return Ok(&[]);
    }
    if p.is_null() {
        return Err(format!("{what} is a null pointer"));
    }
    Ok(std::slice::from_raw_parts(p, n))
}

unsafe fn slice_mut<'a, T>(p: *mut T, n: usize, what: &str) -> Res<&'a mut [T]> {
    if n == 0 {
        return Ok(&mut []);
    }
    if p.is_null() {
        return Err(format!("{what} is a null pointer"));
    }
    Ok(std::slice::from_raw_parts_mut(p, n))
}

unsafe fn c_str(p: *const c_char) -> Option<String> {
    (!p.is_null()).then(|| CStr::from_ptr(p).to_string_lossy().into_owned())
}

/// The folder of a `file:` URI (`file:///a/b`, `file:/a/b`, `file://localhost/a/b`),
/// percent-decoded.
pub fn uri_to_path(uri: &str) -> Option<std::path::PathBuf> {
    let rest = uri.strip_prefix("file:")?;
    let rest = if let Some(r) = rest.strip_prefix("//") {
        r.strip_prefix("localhost").unwrap_or(r)
    } else {
        rest
    };
    let bytes = rest.as_bytes();
    let mut out = Vec::with_capacity(bytes.len());
    let mut i = 0;
    while i < bytes.len() {
        if bytes[i] == b'%' {
            if i + 2 >= bytes.len() {
                return None;
            }
            let h = std::str::from_utf8(&bytes[i + 1..i + 3]).ok()?;
            out.push(u8::from_str_radix(h, 16).ok()?);
            i += 3;
        } else {
            out.push(bytes[i]);
            i += 1;
        }
    }
    Some(std::path::PathBuf::from(String::from_utf8(out).ok()?))
}

fn read_config(resources: Option<String>) -> Res<FmuConfig> {
    let uri = resources
        .ok_or("fmuResourceLocation is null: the FMU's resources/platoon.json is needed")?;
    let dir =
        uri_to_path(&uri).ok_or_else(|| format!("fmuResourceLocation {uri} is not a file: URI"))?;
    let path = dir.join(CONFIG_FILE);
    let text =
        std::fs::read_to_string(&path).map_err(|e| format!("reading {}: {e}", path.display()))?;
    let cfg: FmuConfig =
        serde_json::from_str(&text).map_err(|e| format!("{}: {e}", path.display()))?;
    cfg.validate()
        .map_err(|e| format!("{}: {e}", path.display()))?;
    Ok(cfg)
}

#[no_mangle]
pub extern "C" fn fmi2GetTypesPlatform() -> *const c_char {
    c"default".as_ptr()
}

#[no_mangle]
pub extern "C" fn fmi2GetVersion() -> *const c_char {
    c"2.0".as_ptr()
}

/// # Safety
/// FMI 2.0 calling conventions.
#[no_mangle]
pub unsafe extern "C" fn fmi2Instantiate(
    instance_name: *const c_char,
    fmu_type: c_int,
    guid: *const c_char,
    resource_location: *const c_char,
    functions: *const CallbackFunctions,
    _visible: Fmi2Boolean,
    logging_on: Fmi2Boolean,
) -> Fmi2Component {
    let r = catch_unwind(AssertUnwindSafe(|| {
        let cb = functions.as_ref();
        let name = c_str(instance_name).unwrap_or_default();
        let cname = CString::new(name.replace('\0', " ")).unwrap_or_default();
        let log = |m: &str| {
            if let Some(Some(logger)) = cb.map(|c| c.logger) {
                let msg = CString::new(format!("fmi2Instantiate: {m}").replace('%', "%%"))
                    .unwrap_or_default();
                let env = cb.map_or(std::ptr::null_mut(), |c| c.component_environment);
                logger(
                    env,
                    cname.as_ptr(),
                    FMI2_ERROR,
                    c"logStatusError".as_ptr(),
                    msg.as_ptr(),
                );
            }
        };
        let Some(cb) = cb else {
            return std::ptr::null_mut();
        };
        if fmu_type != FMI2_CO_SIMULATION {
            log(&format!(
                "fmuType {fmu_type}: this FMU is for co-simulation only (fmi2CoSimulation = 1)"
            ));
            return std::ptr::null_mut();
        }
        let cfg = match read_config(c_str(resource_location)) {
            Ok(c) => c,
            Err(m) => {
                log(&m);
                return std::ptr::null_mut();
            }
        };
        let expected = platoon::fmu::guid(&cfg);
        let got = c_str(guid).unwrap_or_default();
        if got != expected {
            log(&format!(
                "fmuGUID {got} is not this binary's {expected} (a modelDescription.xml of another export or version)"
            ));
            return std::ptr::null_mut();
        }
        let inst = Box::new(Instance::new(cname, cb, logging_on != 0, cfg));
        Box::into_raw(inst) as Fmi2Component
    }));
    r.unwrap_or(std::ptr::null_mut())
}

/// # Safety
/// FMI 2.0 calling conventions.
#[no_mangle]
pub unsafe extern "C" fn fmi2FreeInstance(c: Fmi2Component) {
    if c.is_null() {
        return;
    }
    let _ = catch_unwind(AssertUnwindSafe(|| drop(Box::from_raw(c as *mut Instance))));
}

/// # Safety
/// FMI 2.0 calling conventions.
#[no_mangle]
pub unsafe extern "C" fn fmi2SetDebugLogging(
    c: Fmi2Component,
    logging_on: Fmi2Boolean,
    _n: usize,
    _categories: *const *const c_char,
) -> Fmi2Status {
    with(c, "fmi2SetDebugLogging", |i| {
        i.logging_on = logging_on != 0;
        Ok(())
    })
}

/// # Safety
/// FMI 2.0 calling conventions.
#[no_mangle]
pub unsafe extern "C" fn fmi2SetupExperiment(
    c: Fmi2Component,
    _tolerance_defined: Fmi2Boolean,
    _tolerance: f64,
    start_time: f64,
    stop_time_defined: Fmi2Boolean,
    stop_time: f64,
) -> Fmi2Status {
    with(c, "fmi2SetupExperiment", |i| {
        if i.mode != Mode::Instantiated {
            return Err(format!(
                "called in {:?} mode, not after fmi2Instantiate",
                i.mode
            ));
        }
        if !start_time.is_finite() {
            return Err(format!("startTime {start_time}: expected a finite time"));
        }
        if stop_time_defined != 0 && !(stop_time.is_finite() && stop_time >= start_time) {
            return Err(format!(
                "stopTime {stop_time}: expected a finite time >= startTime {start_time}"
            ));
        }
        i.start_time = start_time;
        i.stop_time = (stop_time_defined != 0).then_some(stop_time);
        Ok(())
    })
}

/// # Safety
/// FMI 2.0 calling conventions.
#[no_mangle]
pub unsafe extern "C" fn fmi2EnterInitializationMode(c: Fmi2Component) -> Fmi2Status {
    with(c, "fmi2EnterInitializationMode", |i| {
        if i.mode != Mode::Instantiated {
            return Err(format!("called in {:?} mode", i.mode));
        }
        i.mode = Mode::Initialization;
        Ok(())
    })
}

/// # Safety
/// FMI 2.0 calling conventions.
#[no_mangle]
pub unsafe extern "C" fn fmi2ExitInitializationMode(c: Fmi2Component) -> Fmi2Status {
    with(c, "fmi2ExitInitializationMode", |i| {
        if i.mode != Mode::Initialization {
            return Err(format!(
                "called in {:?} mode, not after fmi2EnterInitializationMode",
                i.mode
            ));
        }
        i.ensure_sim()?;
        i.mode = Mode::StepComplete;
        if i.logging_on {
            i.log(
                FMI2_OK,
                "logAll",
                &format!("initialized: {} vehicles, dt {} s", i.cfg.vehicles, i.dt()),
            );
        }
        Ok(())
    })
}

/// # Safety
/// FMI 2.0 calling conventions.
#[no_mangle]
pub unsafe extern "C" fn fmi2Terminate(c: Fmi2Component) -> Fmi2Status {
    with(c, "fmi2Terminate", |i| {
        if i.mode != Mode::StepComplete {
            return Err(format!(
                "called in {:?} mode, not after initialization",
                i.mode
            ));
        }
        i.mode = Mode::Terminated;
        Ok(())
    })
}

/// # Safety
/// FMI 2.0 calling conventions.
#[no_mangle]
pub unsafe extern "C" fn fmi2Reset(c: Fmi2Component) -> Fmi2Status {
    with(c, "fmi2Reset", |i| {
        let cb = CallbackFunctions {
            logger: i.logger,
            allocate_memory: None,
            free_memory: None,
            step_finished: None,
            component_environment: i.env,
        };
        *i = Instance::new(i.name.clone(), &cb, i.logging_on, i.cfg);
        Ok(())
    })
}

macro_rules! getter {
    ($fn:ident, $ty:ty, $method:ident, $conv:expr) => {
        /// # Safety
        /// FMI 2.0 calling conventions.
        #[no_mangle]
        pub unsafe extern "C" fn $fn(
            c: Fmi2Component,
            vr: *const Fmi2Vr,
            nvr: usize,
            value: *mut $ty,
        ) -> Fmi2Status {
            with(c, stringify!($fn), |i| {
                let vrs = slice(vr, nvr, "vr")?;
                let out = slice_mut(value, nvr, "value")?;
                for (k, &r) in vrs.iter().enumerate() {
                    out[k] = $conv(i.$method(r)?);
                }
                Ok(())
            })
        }
    };
}

getter!(fmi2GetReal, f64, get_real, |x: f64| x);
getter!(fmi2GetInteger, c_int, get_integer, |x: i32| x as c_int);
getter!(fmi2GetBoolean, Fmi2Boolean, get_boolean, |x: bool| x
    as Fmi2Boolean);

macro_rules! setter {
    ($fn:ident, $ty:ty, $vt:expr, $conv:expr) => {
        /// # Safety
        /// FMI 2.0 calling conventions.
        #[no_mangle]
        pub unsafe extern "C" fn $fn(
            c: Fmi2Component,
            vr: *const Fmi2Vr,
            nvr: usize,
            value: *const $ty,
        ) -> Fmi2Status {
            with(c, stringify!($fn), |i| {
                let vrs = slice(vr, nvr, "vr")?;
                let vals = slice(value, nvr, "value")?;
                for (k, &r) in vrs.iter().enumerate() {
                    i.set(r, $vt, $conv(vals[k]))?;
                }
                Ok(())
            })
        }
    };
}

setter!(fmi2SetReal, f64, VarType::Real, Start::Real);
setter!(fmi2SetInteger, c_int, VarType::Integer, |x: c_int| {
    Start::Integer(x)
});
setter!(
    fmi2SetBoolean,
    Fmi2Boolean,
    VarType::Boolean,
    |x: Fmi2Boolean| Start::Boolean(x != 0)
);

/// # Safety
/// FMI 2.0 calling conventions.
#[no_mangle]
pub unsafe extern "C" fn fmi2GetString(
    c: Fmi2Component,
    vr: *const Fmi2Vr,
    nvr: usize,
    _value: *mut *const c_char,
) -> Fmi2Status {
    with(c, "fmi2GetString", |_| {
        match slice(vr, nvr, "vr")?.first() {
            Some(&r) => Err(format!(
                "value reference {r} is not a String variable (the FMU has none)"
            )),
            None => Ok(()),
        }
    })
}

/// # Safety
/// FMI 2.0 calling conventions.
#[no_mangle]
pub unsafe extern "C" fn fmi2SetString(
    c: Fmi2Component,
    vr: *const Fmi2Vr,
    nvr: usize,
    _value: *const *const c_char,
) -> Fmi2Status {
    with(c, "fmi2SetString", |_| {
        match slice(vr, nvr, "vr")?.first() {
            Some(&r) => Err(format!(
                "value reference {r} is not a String variable (the FMU has none)"
            )),
            None => Ok(()),
        }
    })
}

/// # Safety
/// FMI 2.0 calling conventions.
#[no_mangle]
pub unsafe extern "C" fn fmi2DoStep(
    c: Fmi2Component,
    current: f64,
    h: f64,
    _no_set_prior: Fmi2Boolean,
) -> Fmi2Status {
    with(c, "fmi2DoStep", |i| i.do_step(current, h))
}

/// # Safety
/// FMI 2.0 calling conventions.
#[no_mangle]
pub unsafe extern "C" fn fmi2CancelStep(c: Fmi2Component) -> Fmi2Status {
    with(c, "fmi2CancelStep", |_| {
        Err("not supported: fmi2DoStep never returns fmi2Pending".into())
    })
}

/// # Safety
/// FMI 2.0 calling conventions.
#[no_mangle]
pub unsafe extern "C" fn fmi2GetStatus(
    c: Fmi2Component,
    kind: c_int,
    value: *mut Fmi2Status,
) -> Fmi2Status {
    with(c, "fmi2GetStatus", |_| {
        let v = value.as_mut().ok_or("value is a null pointer")?;
        if kind != FMI2_DO_STEP_STATUS {
            return Err(format!(
                "status kind {kind}: only fmi2DoStepStatus (0) is a fmi2Status"
            ));
        }
        *v = FMI2_OK;
        Ok(())
    })
}

/// # Safety
/// FMI 2.0 calling conventions.
#[no_mangle]
pub unsafe extern "C" fn fmi2GetRealStatus(
    c: Fmi2Component,
    kind: c_int,
    value: *mut f64,
) -> Fmi2Status {
    with(c, "fmi2GetRealStatus", |i| {
        let v = value.as_mut().ok_or("value is a null pointer")?;
        if kind != FMI2_LAST_SUCCESSFUL_TIME {
            return Err(format!(
                "status kind {kind}: only fmi2LastSuccessfulTime (2) is a Real"
            ));
        }
        *v = i.now();
        Ok(())
    })
}

/// # Safety
/// FMI 2.0 calling conventions.
#[no_mangle]
pub unsafe extern "C" fn fmi2GetIntegerStatus(
    c: Fmi2Component,
    kind: c_int,
    _value: *mut c_int,
) -> Fmi2Status {
    with(c, "fmi2GetIntegerStatus", |_| {
        Err(format!("status kind {kind}: no Integer status"))
    })
}

/// # Safety
/// FMI 2.0 calling conventions.
#[no_mangle]
pub unsafe extern "C" fn fmi2GetBooleanStatus(
    c: Fmi2Component,
    kind: c_int,
    value: *mut Fmi2Boolean,
) -> Fmi2Status {
    with(c, "fmi2GetBooleanStatus", |i| {
        let v = value.as_mut().ok_or("value is a null pointer")?;
        if kind != FMI2_TERMINATED {
            return Err(format!(
                "status kind {kind}: only fmi2Terminated (3) is a Boolean"
            ));
        }
        *v = (i.mode == Mode::Terminated) as Fmi2Boolean;
        Ok(())
    })
}

/// # Safety
/// FMI 2.0 calling conventions.
#[no_mangle]
pub unsafe extern "C" fn fmi2GetStringStatus(
    c: Fmi2Component,
    kind: c_int,
    _value: *mut *const c_char,
) -> Fmi2Status {
    with(c, "fmi2GetStringStatus", |_| {
        if kind == FMI2_PENDING_STATUS {
            return Err("fmi2PendingStatus: fmi2DoStep never returns fmi2Pending".into());
        }
        Err(format!("status kind {kind}: no String status"))
    })
}

macro_rules! unsupported {
    ($fn:ident ( $($arg:ident : $ty:ty),* ), $why:expr) => {
        /// Not supported (the description says so); answers `fmi2Error`.
        ///
        /// # Safety
        /// FMI 2.0 calling conventions.
        #[no_mangle]
        pub unsafe extern "C" fn $fn(c: Fmi2Component, $($arg: $ty),*) -> Fmi2Status {
            $(let _ = $arg;)*
            with(c, stringify!($fn), |_| Err(format!("not supported: {}", $why)))
        }
    };
}

const NO_STATE: &str = "canGetAndSetFMUstate is false";
unsupported!(fmi2GetFMUstate(s: *mut *mut c_void), NO_STATE);
unsupported!(fmi2SetFMUstate(s: *mut c_void), NO_STATE);
unsupported!(fmi2FreeFMUstate(s: *mut *mut c_void), NO_STATE);
unsupported!(fmi2SerializedFMUstateSize(s: *mut c_void, size: *mut usize), "canSerializeFMUstate is false");
unsupported!(fmi2SerializeFMUstate(s: *mut c_void, b: *mut c_char, size: usize), "canSerializeFMUstate is false");
unsupported!(fmi2DeSerializeFMUstate(b: *const c_char, size: usize, s: *mut *mut c_void), "canSerializeFMUstate is false");
unsupported!(
    fmi2GetDirectionalDerivative(u: *const Fmi2Vr, nu: usize, k: *const Fmi2Vr, nk: usize, dk: *const f64, du: *mut f64),
    "providesDirectionalDerivative is false"
);
unsupported!(
    fmi2SetRealInputDerivatives(vr: *const Fmi2Vr, nvr: usize, order: *const c_int, v: *const f64),
    "canInterpolateInputs is false"
);
unsupported!(
    fmi2GetRealOutputDerivatives(vr: *const Fmi2Vr, nvr: usize, order: *const c_int, v: *mut f64),
    "maxOutputDerivativeOrder is 0"
);

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn uris() {
        for (u, p) in [
            ("file:///tmp/a%20b/resources", "/tmp/a b/resources"),
            ("file:/tmp/x", "/tmp/x"),
            ("file://localhost/tmp/x/", "/tmp/x/"),
        ] {
            assert_eq!(uri_to_path(u).unwrap(), std::path::PathBuf::from(p), "{u}");
        }
        assert!(uri_to_path("http://x/y").is_none());
        assert!(uri_to_path("file:///bad%zz").is_none());
    }
}
