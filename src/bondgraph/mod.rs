//! Bond graph structural analysis: the constraints `S_c` of the seed paper
//! derived from the model `S_m` rather than typed in.
//!
//! - [`graph`]: the data model (Se, Sf, R, C, I, TF, GY, modulated TF/GY and
//!   sources, 0- and 1-junctions, De/Df detectors, activated bonds);
//! - [`parse`]: the line-based model format (`docs/bondgraph.md`);
//! - [`causality`]: SCAP in preferred integral or derivative causality, and
//!   the diagnostic variant with detectors dualized into SSe/SSf;
//! - [`equations`]: the structural model (equations x unknowns), its causal
//!   orientation, elimination along causal paths, state equations;
//! - [`arr`]: ARRs at the junctions that carry a dualized detector (the
//!   paper's eqs. (5), (6) for the wheel);
//! - [`mso`]: every minimal redundant relation (MSO sets), beyond the paper;
//! - [`fsm`]: the fault signature matrix with monitorability and isolability
//!   (the paper's Table 1);
//! - [`expr`]: the small symbolic algebra behind the printed relations.
//!
//! The shipped models (`models/*.bg`) are compiled into the binary.
//! Nothing here prints or exits.

pub mod arr;
pub mod causality;
pub mod equations;
pub mod expr;
pub mod fsm;
pub mod graph;
pub mod mso;
pub mod parse;

pub use arr::{diagnose, Arr, ArrOrigin, Diagnosis};
pub use causality::{
    assign_causality, assign_diagnostic_causality, CausalAssignment, Preference, StorageCausality,
};
pub use equations::{state_equations, EquationSystem, StateEquations};
pub use expr::{Expr, SymKind};
pub use fsm::{FaultSignatureMatrix, FsmJson};
pub use graph::{BondGraph, BondKind, Detector, DetectorKind, Element, ElementKind};
pub use mso::{all_relations, find_msos};
pub use parse::{parse_detector_spec, parse_model, DetectorSpec};

use crate::Error;
use std::path::Path;

/// The RobuCar wheel (Figs. 4(b), 7), as shipped in `models/robucar_wheel.bg`.
pub const ROBUCAR_WHEEL: &str = include_str!("../../models/robucar_wheel.bg");
/// The RobuCar body (Fig. 4(a)), as shipped in `models/robucar_body.bg`.
pub const ROBUCAR_BODY: &str = include_str!("../../models/robucar_body.bg");

/// The link of a follower to the vehicle it follows (Fig. 5: the virtual
/// spring-dashpot, the range sensor, the V2V broadcast), as shipped in
/// `models/robucar_link.bg`.
pub const ROBUCAR_LINK: &str = include_str!("../../models/robucar_link.bg");

/// The shipped models: (name, text).
pub const SHIPPED_MODELS: [(&str, &str); 3] = [
    ("robucar_wheel", ROBUCAR_WHEEL),
    ("robucar_body", ROBUCAR_BODY),
    ("robucar_link", ROBUCAR_LINK),
];

/// A shipped model by name (`robucar_wheel`, `robucar_body`,
/// `robucar_link`).
pub fn shipped_model(name: &str) -> Option<crate::Result<BondGraph>> {
    SHIPPED_MODELS
        .iter()
        .find(|(n, _)| *n == name)
        .map(|(n, text)| {
            let path = format!("models/{n}.bg");
            parse_model(text, Path::new(&path))
        })
}

/// Loads a model: `None` is the shipped wheel, a shipped model's name
/// selects it, anything else is read as a file path.
pub fn load_model(spec: Option<&str>) -> crate::Result<BondGraph> {
    let spec = spec.unwrap_or("robucar_wheel");
    if let Some(g) = shipped_model(spec) {
        return g;
    }
    let path = Path::new(spec);
    let text = std::fs::read_to_string(path).map_err(|e| {
        Error::Usage(format!(
            "cannot read model '{spec}': {e} (shipped models: {})",
            SHIPPED_MODELS.map(|(n, _)| n).join(", ")
        ))
    })?;
    parse_model(&text, path)
}

/// Applies a what-if on the sensors: adds detectors written
/// `Df:NAME@JUNCTION` / `De:NAME@JUNCTION`, removes detectors by name
/// (`w`, `Df:w` or `D_f:w`). Bad values are [`Error::Usage`].
pub fn apply_sensor_changes(
    g: &mut BondGraph,
    add: &[String],
    remove: &[String],
) -> crate::Result<()> {
    for r in remove {
        if !g.remove_detector(r) {
            let have: Vec<String> = g.detectors.iter().map(|d| d.name.clone()).collect();
            return Err(Error::Usage(format!(
                "no detector '{r}' to remove in model {} (detectors: {})",
                g.name,
                if have.is_empty() {
                    "none".into()
                } else {
                    have.join(", ")
                }
            )));
        }
    }
    for a in add {
        let spec =
            parse_detector_spec(a).map_err(|(_, m)| Error::Usage(format!("--add-sensor: {m}")))?;
        let Some(j) = g.node(&spec.junction) else {
            return Err(Error::Usage(format!(
                "--add-sensor {a}: model {} has no junction '{}'",
                g.name, spec.junction
            )));
        };
        g.add_detector(spec.kind, &spec.name, j)
            .map_err(|e| Error::Usage(format!("--add-sensor {a}: {}", e.message)))?;
    }
    Ok(())
}

/// The fault signature matrix of the shipped wheel model (the seed paper's
/// Table 1), what a campaign report sets beside the measured detection.
pub fn wheel_fsm() -> crate::Result<FaultSignatureMatrix> {
    fault_signature_matrix(&load_model(None)?, false)
}

/// The fault signature matrix of `g`: its columns are the ARRs of the causal
/// procedure, or with `all_relations` every minimal redundant relation.
pub fn fault_signature_matrix(g: &BondGraph, all: bool) -> crate::Result<FaultSignatureMatrix> {
    let d = diagnose(g)?;
    let arrs = if all {
        all_relations(g, &d)
    } else {
        d.arrs.clone()
    };
    Ok(FaultSignatureMatrix::new(
        &d.model,
        d.components.clone(),
        arrs,
    ))
}

/// What `platoon fsm` asks for.
#[derive(Debug, Clone, Default)]
pub struct FsmRequest {
    /// A model file path or a shipped model name; `None` = the RobuCar wheel.
    pub model: Option<String>,
    pub json: bool,
    pub all_relations: bool,
    /// Sensors to add (what-if), in the model file's detector syntax.
    pub add_sensor: Vec<String>,
    /// Sensors to remove (what-if), by name.
    pub remove_sensor: Vec<String>,
}

/// Runs `platoon fsm`: returns the text (table or JSON) to print on stdout.
pub fn fsm_command(req: &FsmRequest) -> crate::Result<String> {
    let mut g = load_model(req.model.as_deref())?;
    apply_sensor_changes(&mut g, &req.add_sensor, &req.remove_sensor)?;
    let fsm = fault_signature_matrix(&g, req.all_relations)?;
    if req.json {
        Ok(fsm.to_json_string())
    } else {
        Ok(fsm.to_table())
    }
}
