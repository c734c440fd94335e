//! The FMI 2.0 co-simulation FMU's variables (docs/fmu.md): ONE table, from
//! which `platoon fmu export` writes `modelDescription.xml` and by which the
//! cdylib (`fmu/`, crate `platoon-fmu`) gets and sets values, so that the
//! two cannot disagree. The cdylib regenerates the description from the
//! export's [`FmuConfig`] (`resources/platoon.json`) and refuses an
//! instantiation whose GUID (a hash of the description) differs.

use crate::faults::{Component, SensorMode};
use crate::model::Params;
use crate::reconfig::{Policy, ReconfigurationPolicy};
use crate::sim::scenario::{DEFAULT_DIAG_PERIOD, DEFAULT_DT};
use serde::{Deserialize, Serialize};

/// The `modelIdentifier`: the shared library is `binaries/linux64/platoon_fmu.so`.
pub const MODEL_IDENTIFIER: &str = "platoon_fmu";
/// Where the export puts its configuration inside the FMU.
pub const CONFIG_FILE: &str = "platoon.json";
/// Most vehicles an exported FMU may have: the model's own limit
/// (`Params::validate` refuses more), not a copy of it.
pub use crate::model::MAX_VEHICLES;
/// How far a communication step may be from a whole number of steps `dt`,
/// relative to one step.
pub const STEP_TOLERANCE: f64 = 1e-6;

/// What an export fixes: the platoon's size (the variables) and the
/// policy's start value.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FmuConfig {
    pub vehicles: usize,
    /// The `policy` parameter's start value (its id, [`Policy::id`]).
    pub policy: u32,
}

impl Default for FmuConfig {
    fn default() -> Self {
        FmuConfig {
            vehicles: Params::default().platoon.vehicles,
            policy: Policy::Paper.id(),
        }
    }
}

impl FmuConfig {
    pub fn validate(&self) -> Result<(), crate::Invalid> {
        if !(2..=MAX_VEHICLES).contains(&self.vehicles) {
            return Err(crate::Invalid::new(
                "vehicles",
                format!(
                    "an FMU has 2 to {MAX_VEHICLES} vehicles, got {}",
                    self.vehicles
                ),
            ));
        }
        policy_from_id(self.policy).map(|_| ()).ok_or_else(|| {
            crate::Invalid::new("policy", format!("unknown policy id {}", self.policy))
        })
    }
}

/// The policy of an id ([`Policy::id`]).
pub fn policy_from_id(id: u32) -> Option<Policy> {
    Policy::ALL.into_iter().find(|p| p.id() == id)
}

/// The fault component of an id of the `fault_component` inputs: 1 to 9 in
/// the order of [`Component::ALL`] (the paper's Table 1).
pub fn component_from_id(id: i32) -> Option<Component> {
    usize::try_from(id)
        .ok()
        .and_then(|i| i.checked_sub(1))
        .and_then(|i| Component::ALL.get(i).copied())
}

/// The sensor mode of an id of the `fault_mode` inputs ([`SensorMode::id`]).
pub fn sensor_mode_from_id(id: i32) -> Option<SensorMode> {
    SensorMode::ALL
        .into_iter()
        .find(|m| m.id() as i64 == id as i64)
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum VarType {
    Real,
    Integer,
    Boolean,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Causality {
    Parameter,
    Input,
    Output,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Variability {
    Fixed,
    Discrete,
    Continuous,
}

/// A start value.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Start {
    Real(f64),
    Integer(i32),
    Boolean(bool),
}

/// A model parameter the FMU exposes: its `params.toml` key and place in [`Params`].
pub struct ModelParam {
    pub name: &'static str,
    pub unit: &'static str,
    pub description: &'static str,
    pub get: fn(&mut Params) -> &mut f64,
}

/// The model parameters exposed as FMU parameters (docs/parameters.md).
pub const MODEL_PARAMS: &[ModelParam] = &[
    ModelParam {
        name: "vehicle.mass",
        unit: "kg",
        description: "vehicle mass m",
        get: |p| &mut p.vehicle.mass,
    },
    ModelParam {
        name: "vehicle.yaw_inertia",
        unit: "kg.m2",
        description: "yaw moment of inertia J",
        get: |p| &mut p.vehicle.yaw_inertia,
    },
    ModelParam {
        name: "vehicle.wheel_radius",
        unit: "m",
        description: "wheel radius",
        get: |p| &mut p.vehicle.wheel_radius,
    },
    ModelParam {
        name: "vehicle.mu",
        unit: "1",
        description: "tyre-road friction coefficient",
        get: |p| &mut p.vehicle.mu,
    },
    ModelParam {
        name: "vehicle.c_x",
        unit: "N.s/m",
        description: "longitudinal slip R-element C_x",
        get: |p| &mut p.vehicle.c_x,
    },
    ModelParam {
        name: "vehicle.c_y",
        unit: "N.s/m",
        description: "lateral slip R-element C_y",
        get: |p| &mut p.vehicle.c_y,
    },
    ModelParam {
        name: "vehicle.c_rr",
        unit: "1",
        description: "rolling-resistance coefficient",
        get: |p| &mut p.vehicle.c_rr,
    },
    ModelParam {
        name: "vehicle.c_aero",
        unit: "kg/m",
        description: "aerodynamic coefficient 1/2 rho C_d A",
        get: |p| &mut p.vehicle.c_aero,
    },
    ModelParam {
        name: "vehicle.motor.r_m",
        unit: "Ohm",
        description: "winding resistance R_m",
        get: |p| &mut p.vehicle.motor.r_m,
    },
    ModelParam {
        name: "vehicle.motor.l_m",
        unit: "H",
        description: "winding inductance L_m",
        get: |p| &mut p.vehicle.motor.l_m,
    },
    ModelParam {
        name: "vehicle.motor.k",
        unit: "N.m/A",
        description: "torque / back-EMF constant k",
        get: |p| &mut p.vehicle.motor.k,
    },
    ModelParam {
        name: "vehicle.motor.r_a",
        unit: "N.m.s/rad",
        description: "axle viscous friction R_a",
        get: |p| &mut p.vehicle.motor.r_a,
    },
    ModelParam {
        name: "vehicle.motor.j_a",
        unit: "kg.m2",
        description: "axle and wheel inertia J_a",
        get: |p| &mut p.vehicle.motor.j_a,
    },
    ModelParam {
        name: "platoon.s_ref",
        unit: "m",
        description: "reference interdistance, centre to centre",
        get: |p| &mut p.platoon.s_ref,
    },
    ModelParam {
        name: "platoon.k_s",
        unit: "V/m",
        description: "interdistance law's virtual spring K_s",
        get: |p| &mut p.platoon.k_s,
    },
    ModelParam {
        name: "platoon.b_s",
        unit: "V.s/m",
        description: "interdistance law's virtual dashpot B_s",
        get: |p| &mut p.platoon.b_s,
    },
    ModelParam {
        name: "platoon.u_min",
        unit: "V",
        description: "lowest follower voltage",
        get: |p| &mut p.platoon.u_min,
    },
    ModelParam {
        name: "platoon.u_max",
        unit: "V",
        description: "highest follower voltage (the supply)",
        get: |p| &mut p.platoon.u_max,
    },
    ModelParam {
        name: "platoon.lane_width",
        unit: "m",
        description: "lane width",
        get: |p| &mut p.platoon.lane_width,
    },
    ModelParam {
        name: "platoon.alpha_e",
        unit: "rad",
        description: "extra steering angle of a vehicle leaving the platoon",
        get: |p| &mut p.platoon.alpha_e,
    },
    ModelParam {
        name: "platoon.range",
        unit: "m",
        description: "reach of each vehicle's forward range sensor",
        get: |p| &mut p.platoon.range,
    },
];

/// What a variable is, for the cdylib.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    /// Integration step [s].
    Dt,
    /// Diagnosis period [s].
    DiagPeriod,
    ThresholdR1,
    ThresholdR2,
    Debounce,
    Policy,
    /// [`MODEL_PARAMS`]`[i]`.
    Model(usize),
    /// Initial gap `X_v - X_{v+1}` of follower `v + 1` (`v` 0-based).
    InitialGap(usize),
    /// The leader's voltage command.
    LeadVoltage,
    /// Per vehicle and wheel (0-based).
    FaultOn(usize, usize),
    FaultComponent(usize, usize),
    FaultMode(usize, usize),
    FaultMagnitude(usize, usize),
    /// Column `c` of a `timeseries.csv` row (`sim::scenario::row`).
    Column(usize),
    /// Wheel declared faulty by the diagnoser.
    Declared(usize, usize),
    Collision,
    LaneDeparture,
}

/// One variable of the FMU.
#[derive(Debug, Clone, PartialEq)]
pub struct Variable {
    pub vr: u32,
    pub name: String,
    pub causality: Causality,
    pub variability: Variability,
    pub ty: VarType,
    pub unit: Option<&'static str>,
    pub start: Option<Start>,
    pub description: String,
    pub kind: Kind,
}

/// Unit of each `timeseries.csv` quantity (docs/interface.md).
fn column_unit(col: &str) -> Option<&'static str> {
    let q = col.rsplit('.').next().unwrap_or(col);
    Some(match q {
        "X" | "Y" => "m",
        "theta" => "rad",
        "vx" | "vy" | "mean_speed" => "m/s",
        "yaw_rate" | "w" => "rad/s",
        "U" | "r1" => "V",
        "i" => "A",
        "r2" => "N.m",
        "density" => "1/km",
        "flow" => "1/h",
        _ if col.starts_with("gap") => "m",
        _ => return None,
    })
}

fn column_description(col: &str) -> String {
    let q = col.rsplit('.').next().unwrap_or(col);
    let d = match q {
        "X" => "position along the lane (road frame)",
        "Y" => "position to the left of the lane's centre line",
        "theta" => "heading, counter-clockwise from X",
        "vx" => "forward velocity (body frame)",
        "vy" => "leftward velocity (body frame)",
        "yaw_rate" => "yaw rate, counter-clockwise",
        "in_platoon" => "false once the vehicle has been removed",
        "in_lane" => "some of its footprint is on the lane",
        "predecessor" => {
            "the vehicle it follows (1-based); 0 on the leader's profile; NaN once removed"
        }
        "U" => "voltage applied to the winding",
        "i" => "winding current",
        "w" => "wheel speed",
        "r1" => "ARR1 residual of the last diagnosis window",
        "r2" => "ARR2 residual of the last diagnosis window",
        "density" => "1 / mean headway of the members in the lane; NaN with fewer than two",
        "mean_speed" => "mean X speed of the members in the lane; NaN with none",
        "flow" => "density times mean speed; NaN with fewer than two",
        _ if col.starts_with("gap") => {
            "X of the vehicle it follows minus its own X; NaN without a predecessor"
        }
        _ => "",
    };
    format!("as timeseries.csv's {col}: {d}")
}

/// Every variable of an FMU of `cfg`, value references 1, 2, ... in order.
pub fn variables(cfg: &FmuConfig) -> Vec<Variable> {
    let mut vs: Vec<Variable> = Vec::new();
    let defaults = Params::default();
    let th = crate::fdi::Thresholds::default();
    let mut push = |name: String,
                    causality: Causality,
                    variability: Variability,
                    ty: VarType,
                    unit: Option<&'static str>,
                    start: Option<Start>,
                    description: String,
                    kind: Kind| {
        let vr = vs.len() as u32 + 1;
        vs.push(Variable {
            vr,
            name,
            causality,
            variability,
            ty,
            unit,
            start,
            description,
            kind,
        });
    };
    use Causality::*;
    use VarType::*;
    use Variability::*;
    let param = |x: f64| Some(Start::Real(x));
    push(
        "dt".into(),
        Parameter,
        Fixed,
        Real,
        Some("s"),
        param(DEFAULT_DT),
        "integration step; every communication step is a whole number of them".into(),
        Kind::Dt,
    );
    push(
        "diag_period".into(),
        Parameter,
        Fixed,
        Real,
        Some("s"),
        param(DEFAULT_DIAG_PERIOD),
        "diagnosis (residual window) period, rounded to a whole number of steps".into(),
        Kind::DiagPeriod,
    );
    push(
        "fdi.r1".into(),
        Parameter,
        Fixed,
        Real,
        Some("V"),
        param(th.r1),
        "threshold of |r1|".into(),
        Kind::ThresholdR1,
    );
    push(
        "fdi.r2".into(),
        Parameter,
        Fixed,
        Real,
        Some("N.m"),
        param(th.r2),
        "threshold of |r2|".into(),
        Kind::ThresholdR2,
    );
    push(
        "fdi.debounce".into(),
        Parameter,
        Fixed,
        Integer,
        None,
        Some(Start::Integer(th.debounce as i32)),
        "consecutive samples out of the thresholds before a wheel is declared faulty".into(),
        Kind::Debounce,
    );
    let policies: Vec<String> = Policy::ALL
        .iter()
        .map(|p| format!("{} {}", p.id(), p.name()))
        .collect();
    push(
        "policy".into(),
        Parameter,
        Fixed,
        Integer,
        None,
        Some(Start::Integer(cfg.policy as i32)),
        format!("reconfiguration policy: {}", policies.join(", ")),
        Kind::Policy,
    );
    for (i, m) in MODEL_PARAMS.iter().enumerate() {
        let mut p = defaults.clone();
        let x = *(m.get)(&mut p);
        push(
            m.name.into(),
            Parameter,
            Fixed,
            Real,
            Some(m.unit),
            param(x),
            m.description.into(),
            Kind::Model(i),
        );
    }
    let gaps = &defaults.platoon.initial_gaps;
    for v in 0..cfg.vehicles - 1 {
        let g = gaps.get(v).copied().unwrap_or(defaults.platoon.s_ref);
        push(
            format!("platoon.initial_gap{}", v + 1),
            Parameter,
            Fixed,
            Real,
            Some("m"),
            param(g),
            format!("initial centre-to-centre gap X{} - X{}", v + 1, v + 2),
            Kind::InitialGap(v),
        );
    }
    push("leader.U_cmd".into(), Input, Continuous, Real, Some("V"), param(defaults.platoon.u_lead),
        "the leader's voltage command, held over each communication step (0 V: the stop scenario's stop)".into(),
        Kind::LeadVoltage);
    let components: Vec<String> = Component::ALL
        .iter()
        .enumerate()
        .map(|(i, c)| format!("{} {}", i + 1, c.name()))
        .collect();
    for v in 0..cfg.vehicles {
        for j in 0..4 {
            let w = format!("veh{}.wheel{}", v + 1, j + 1);
            push(
                format!("{w}.fault_on"),
                Input,
                Discrete,
                Boolean,
                None,
                Some(Start::Boolean(false)),
                "a fault acts on this wheel (abrupt, from the communication point it turns on)"
                    .into(),
                Kind::FaultOn(v, j),
            );
            push(
                format!("{w}.fault_component"),
                Input,
                Discrete,
                Integer,
                None,
                Some(Start::Integer(1)),
                format!("the faulty component: {}", components.join(", ")),
                Kind::FaultComponent(v, j),
            );
            push(
                format!("{w}.fault_mode"),
                Input,
                Discrete,
                Integer,
                None,
                Some(Start::Integer(0)),
                "a sensor fault's mode: 0 bias, 1 gain, 2 stuck".into(),
                Kind::FaultMode(v, j),
            );
            push(format!("{w}.fault_magnitude"), Input, Discrete, Real, None, param(0.0),
                "the fault's magnitude d (docs/model.md: relative for parameters and gains, A or rad/s for a bias, N.m for tau)".into(),
                Kind::FaultMagnitude(v, j));
        }
    }
    for (c, col) in crate::sim::scenario::columns(cfg.vehicles)
        .iter()
        .enumerate()
    {
        if c == 0 {
            continue; // t: the FMU's own time
        }
        let boolean = col.ends_with(".in_platoon") || col.ends_with(".in_lane");
        let (ty, variability) = if boolean {
            (Boolean, Discrete)
        } else {
            (Real, Continuous)
        };
        push(
            col.clone(),
            Output,
            variability,
            ty,
            column_unit(col),
            None,
            column_description(col),
            Kind::Column(c),
        );
        if let Some(w) = col.strip_suffix(".r2") {
            let (v, j) = wheel_of(w);
            push(
                format!("{w}.declared"),
                Output,
                Discrete,
                Boolean,
                None,
                None,
                "the diagnoser declared this wheel faulty".into(),
                Kind::Declared(v, j),
            );
        }
    }
    push(
        "collision".into(),
        Output,
        Discrete,
        Boolean,
        None,
        None,
        "two vehicles' footprints overlapped".into(),
        Kind::Collision,
    );
    push(
        "lane_departure".into(),
        Output,
        Discrete,
        Boolean,
        None,
        None,
        "a platoon member left the lane".into(),
        Kind::LaneDeparture,
    );
    vs
}

/// `(v, j)`, 0-based, of `veh{v}.wheel{j}`.
fn wheel_of(w: &str) -> (usize, usize) {
    let (veh, wheel) = w.split_once(".wheel").expect("veh{v}.wheel{j}");
    let v: usize = veh
        .trim_start_matches("veh")
        .parse()
        .expect("vehicle number");
    let j: usize = wheel.parse().expect("wheel number");
    (v - 1, j - 1)
}

fn xml_escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

fn real_text(x: f64) -> String {
    // shortest round-trip form, with a decimal point or exponent
    let s = format!("{x:?}");
    s
}

/// `modelDescription.xml` of an FMU of `cfg`, GUID included (a hash of the
/// rest, so that a binary built from another table refuses it).
pub fn model_description(cfg: &FmuConfig) -> String {
    let body = model_description_with_guid(cfg, "GUID");
    let guid = guid_of(&body);
    model_description_with_guid(cfg, &guid)
}

/// The GUID of an FMU of `cfg`.
pub fn guid(cfg: &FmuConfig) -> String {
    guid_of(&model_description_with_guid(cfg, "GUID"))
}

fn guid_of(body: &str) -> String {
    use sha2::{Digest, Sha256};
    let h = Sha256::digest(body.as_bytes());
    let x: String = h.iter().take(16).map(|b| format!("{b:02x}")).collect();
    format!(
        "{{{}-{}-{}-{}-{}}}",
        &x[0..8],
        &x[8..12],
        &x[12..16],
        &x[16..20],
        &x[20..32]
    )
}

fn model_description_with_guid(cfg: &FmuConfig, guid: &str) -> String {
    use std::fmt::Write;
    let vars = variables(cfg);
    let mut units: Vec<&str> = vars.iter().filter_map(|v| v.unit).collect();
    units.sort_unstable();
    units.dedup();
    let mut x = String::new();
    let _ = writeln!(x, r#"<?xml version="1.0" encoding="UTF-8"?>"#);
    let _ = writeln!(
        x,
        r#"<fmiModelDescription fmiVersion="2.0" modelName="platoon" guid="{guid}" description="A platoon of {n} electric vehicles (multilevel bond-graph model) with its ARR diagnoser and reconfiguration policy" generationTool="platoon {ver}" variableNamingConvention="structured" numberOfEventIndicators="0">"#,
        n = cfg.vehicles,
        ver = env!("CARGO_PKG_VERSION"),
    );
    let _ = writeln!(
        x,
        r#"  <CoSimulation modelIdentifier="{MODEL_IDENTIFIER}" canHandleVariableCommunicationStepSize="true" canInterpolateInputs="false" canBeInstantiatedOnlyOncePerProcess="false" canNotUseMemoryManagementFunctions="true" canGetAndSetFMUstate="false" canSerializeFMUstate="false" providesDirectionalDerivative="false"/>"#
    );
    let _ = writeln!(x, "  <UnitDefinitions>");
    for u in &units {
        let _ = writeln!(x, r#"    <Unit name="{}"/>"#, xml_escape(u));
    }
    let _ = writeln!(x, "  </UnitDefinitions>");
    let _ = writeln!(
        x,
        r#"  <DefaultExperiment startTime="0.0" stopTime="60.0" stepSize="{DEFAULT_DIAG_PERIOD:?}"/>"#
    );
    let _ = writeln!(x, "  <ModelVariables>");
    for v in &vars {
        let causality = match v.causality {
            Causality::Parameter => "parameter",
            Causality::Input => "input",
            Causality::Output => "output",
        };
        let variability = match v.variability {
            Variability::Fixed => "fixed",
            Variability::Discrete => "discrete",
            Variability::Continuous => "continuous",
        };
        let _ = writeln!(
            x,
            r#"    <ScalarVariable name="{}" valueReference="{}" causality="{causality}" variability="{variability}" description="{}">"#,
            xml_escape(&v.name),
            v.vr,
            xml_escape(&v.description)
        );
        let unit = v
            .unit
            .map(|u| format!(r#" unit="{}""#, xml_escape(u)))
            .unwrap_or_default();
        let start = match v.start {
            None => String::new(),
            Some(Start::Real(r)) => format!(r#" start="{}""#, real_text(r)),
            Some(Start::Integer(i)) => format!(r#" start="{i}""#),
            Some(Start::Boolean(b)) => format!(r#" start="{b}""#),
        };
        let ty = match v.ty {
            VarType::Real => "Real",
            VarType::Integer => "Integer",
            VarType::Boolean => "Boolean",
        };
        let unit = if v.ty == VarType::Real {
            unit
        } else {
            String::new()
        };
        let _ = writeln!(x, "      <{ty}{unit}{start}/>");
        let _ = writeln!(x, "    </ScalarVariable>");
    }
    let _ = writeln!(x, "  </ModelVariables>");
    let _ = writeln!(x, "  <ModelStructure>");
    let outputs: Vec<usize> = vars
        .iter()
        .enumerate()
        .filter(|(_, v)| v.causality == Causality::Output)
        .map(|(i, _)| i + 1)
        .collect();
    for tag in ["Outputs", "InitialUnknowns"] {
        let _ = writeln!(x, "    <{tag}>");
        for i in &outputs {
            let _ = writeln!(x, r#"      <Unknown index="{i}"/>"#);
        }
        let _ = writeln!(x, "    </{tag}>");
    }
    let _ = writeln!(x, "  </ModelStructure>");
    let _ = writeln!(x, "</fmiModelDescription>");
    x
}

/// The FMU's file tree: `(path in the zip, bytes)`, the shared library
/// `lib` included.
pub fn fmu_files(cfg: &FmuConfig, lib: Vec<u8>) -> Vec<(String, Vec<u8>)> {
    let config = serde_json::to_string_pretty(cfg).expect("a config serialises");
    vec![
        (
            "modelDescription.xml".into(),
            model_description(cfg).into_bytes(),
        ),
        (format!("binaries/linux64/{MODEL_IDENTIFIER}.so"), lib),
        (format!("resources/{CONFIG_FILE}"), config.into_bytes()),
        (
            "documentation/index.html".into(),
            documentation(cfg).into_bytes(),
        ),
    ]
}

/// `documentation/index.html`: the variables as a table.
fn documentation(cfg: &FmuConfig) -> String {
    let mut s = format!(
        "<!DOCTYPE html>\n<html><head><meta charset=\"utf-8\"><title>platoon FMU</title></head><body>\n\
         <h1>platoon: {} vehicles</h1>\n<p>FMI 2.0 co-simulation. Every communication step is a whole \
         number of <code>dt</code>.</p>\n<table>\n<tr><th>name</th><th>causality</th><th>type</th>\
         <th>unit</th><th>start</th><th>description</th></tr>\n",
        cfg.vehicles
    );
    for v in variables(cfg) {
        s += &format!(
            "<tr><td>{}</td><td>{:?}</td><td>{:?}</td><td>{}</td><td>{}</td><td>{}</td></tr>\n",
            xml_escape(&v.name),
            v.causality,
            v.ty,
            v.unit.unwrap_or(""),
            v.start.map(start_text).unwrap_or_default(),
            xml_escape(&v.description)
        );
    }
    s + "</table>\n</body></html>\n"
}

/// A start value as docs/fmu.md writes it.
pub fn start_text(s: Start) -> String {
    match s {
        Start::Real(r) => real_text(r),
        Start::Integer(i) => i.to_string(),
        Start::Boolean(b) => b.to_string(),
    }
}

/// The variables as docs/fmu.md tabulates them: one row per pattern
/// (`veh{v}`, `wheel{j}`, `gap{v}`, `initial_gap{v}`), from the default export.
pub fn variables_markdown() -> String {
    let mut out = String::from(
        "| name | causality | type | unit | start | description |\n|---|---|---|---|---|---|\n",
    );
    let mut seen = std::collections::BTreeSet::new();
    for v in variables(&FmuConfig::default()) {
        let pattern = generalise(&v.name);
        if !seen.insert(pattern.clone()) {
            continue;
        }
        let causality = match v.causality {
            Causality::Parameter => "parameter",
            Causality::Input => "input",
            Causality::Output => "output",
        };
        out += &format!(
            "| `{pattern}` | {causality} | {:?} | {} | {} | {} |\n",
            v.ty,
            v.unit.unwrap_or(""),
            v.start.map(start_text).unwrap_or_default(),
            v.description.replace('|', "\\|")
        );
    }
    out
}

/// `veh3.wheel2.r1` -> `veh{v}.wheel{j}.r1`, `gap2` -> `gap{v}`.
fn generalise(name: &str) -> String {
    name.split('.')
        .map(|part| {
            for (prefix, var) in [
                ("veh", "{v}"),
                ("wheel", "{j}"),
                ("gap", "{v}"),
                ("initial_gap", "{v}"),
            ] {
                if let Some(rest) = part.strip_prefix(prefix) {
                    if !rest.is_empty() && rest.bytes().all(|b| b.is_ascii_digit()) {
                        return format!("{prefix}{var}");
                    }
                }
            }
            part.to_string()
        })
        .collect::<Vec<_>>()
        .join(".")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn table_is_consistent() {
        for n in [2, 4, 7] {
            let cfg = FmuConfig {
                vehicles: n,
                policy: 0,
            };
            let vs = variables(&cfg);
            let mut names: Vec<&str> = vs.iter().map(|v| v.name.as_str()).collect();
            names.sort_unstable();
            let len = names.len();
            names.dedup();
            assert_eq!(names.len(), len, "unique names");
            for (i, v) in vs.iter().enumerate() {
                assert_eq!(v.vr as usize, i + 1);
                // inputs and parameters have a start value, outputs none
                assert_eq!(
                    v.start.is_some(),
                    v.causality != Causality::Output,
                    "{}",
                    v.name
                );
                assert!(v.ty == VarType::Real || v.variability != Variability::Continuous);
            }
            // every timeseries column but t is an output
            for col in crate::sim::scenario::columns(n).iter().skip(1) {
                assert!(
                    vs.iter()
                        .any(|v| &v.name == col && v.causality == Causality::Output),
                    "{col}"
                );
            }
            let declared = vs
                .iter()
                .filter(|v| matches!(v.kind, Kind::Declared(..)))
                .count();
            assert_eq!(declared, 4 * n);
        }
    }

    #[test]
    fn ids_round_trip() {
        for (i, c) in Component::ALL.iter().enumerate() {
            assert_eq!(component_from_id(i as i32 + 1), Some(*c));
        }
        for bad in [0, 10, -1, i32::MIN, i32::MAX] {
            assert_eq!(component_from_id(bad), None);
        }
        for m in SensorMode::ALL {
            assert_eq!(sensor_mode_from_id(m.id() as i32), Some(m));
        }
        assert_eq!(sensor_mode_from_id(3), None);
        for p in Policy::ALL {
            assert_eq!(policy_from_id(p.id()), Some(p));
        }
    }

    /// docs/fmu.md's table is the one generated from the variable table.
    #[test]
    fn docs_table_is_the_variable_table() {
        let doc =
            std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/docs/fmu.md")).unwrap();
        let table = variables_markdown();
        assert!(
            doc.contains(&table),
            "docs/fmu.md's variable table is stale; the table is:\n{table}"
        );
    }

    #[test]
    fn guid_changes_with_the_table() {
        let a = FmuConfig::default();
        let b = FmuConfig { vehicles: 3, ..a };
        assert_ne!(guid(&a), guid(&b));
        assert!(model_description(&a).contains(&guid(&a)));
    }
}
