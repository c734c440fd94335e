//! `scenario` outputs: `timeseries.csv`, `summary.json` and the SVG plots.

use super::plots;
use crate::sim::ScenarioResult;
use crate::store::{csv_number, OutputDir};
use crate::{Error, Result};
use serde_json::json;
use std::path::{Path, PathBuf};

/// `timeseries.csv` as bytes (columns of docs/interface.md, empty cells for undefined values).
pub fn timeseries_csv(r: &ScenarioResult) -> Result<Vec<u8>> {
    let mut w = csv::Writer::from_writer(Vec::new());
    let err = |e: csv::Error| Error::csv("timeseries.csv", e);
    w.write_record(&r.timeseries.columns).map_err(err)?;
    for row in &r.timeseries.rows {
        w.write_record(row.iter().map(|&x| csv_number(x)))
            .map_err(err)?;
    }
    w.into_inner()
        .map_err(|e| Error::io("timeseries.csv", e.into_error()))
}

/// `summary.json`.
pub fn summary_json(r: &ScenarioResult) -> serde_json::Value {
    let spec = &r.spec;
    let run = &spec.run;
    let energy = r.energy.map(|e| {
        json!({
            "supplied_J": e.energy.supplied,
            "winding_loss_J": e.energy.winding,
            "axle_loss_J": e.energy.axle,
            "slip_loss_J": e.energy.slip,
            "fault_drag_loss_J": e.energy.drag,
            "road_loss_J": e.energy.road,
            "kinetic_change_J": e.kinetic_end - e.kinetic_start,
            "magnetic_change_J": e.magnetic_end - e.magnetic_start,
            "relative_imbalance": e.relative_imbalance(),
        })
    });
    let mut parameters = r.spec.run.params.named();
    if let Some(obj) = parameters.as_object_mut() {
        obj.insert(
            "simulation".into(),
            json!({
                "dt_s": run.dt,
                "diagnosis_period_s": run.steps_per_sample() as f64 * run.dt,
                "duration_s": run.duration,
                "output_period_s": spec.output_period,
                "precision": r.precision,
            }),
        );
        obj.insert(
            "lead_profile".into(),
            json!(run
                .lead
                .points()
                .map(|(t, u)| json!({"t_s": t, "U_V": u}))
                .collect::<Vec<_>>()),
        );
        obj.insert("mission".into(), json!(spec.criteria));
    }
    let faults: Vec<_> = run
        .faults
        .iter()
        .map(|f| {
            json!({
                "vehicle": f.vehicle + 1, "wheel": f.wheel + 1, "component": f.component.name(),
                "sensor_mode": f.sensor_mode, "profile": f.profile, "magnitude": f.magnitude, "onset_s": f.onset_s,
            })
        })
        .collect();
    json!({
        "scenario": spec.name.name(),
        "policy": crate::reconfig::ReconfigurationPolicy::name(&run.policy),
        "final_X": r.final_x,
        "detections": r.detections,
        "declarations": r.declarations,
        "reconfigurations": r.reconfigurations,
        "outcome": r.outcome.name(),
        "collision": r.monitor.collision.map(|(t, a, b)| json!({"t": t, "vehicles": [a, b]})),
        "lane_departure": r.monitor.lane_departure.map(|(t, v)| json!({"t": t, "vehicle": v})),
        "progress_ratio": r.mission.progress_ratio,
        "reference_leader_distance_m": r.reference_distance,
        "vehicles_removed": r.mission.vehicles_removed,
        "wheels_freed": r.mission.wheels_freed,
        "min_gap_m": r.monitor.min_gap,
        "max_abs_Y_m": r.monitor.max_abs_y,
        "collision_margin_m": r.margins.collision_m,
        "lane_margin_m": r.margins.lane_m,
        "progress_margin": r.margins.progress,
        "string": {
            "max_spacing_error_m": r.string_metrics.max_spacing_error_m,
            "spacing_amplification": r.string_metrics.amplification,
            "min_ttc_s": r.string_metrics.min_ttc_s,
            "speed_undershoot_m_s": r.string_metrics.undershoot_m_s,
            "speed_overshoot_m_s": r.string_metrics.overshoot_m_s,
            "spacing_errors_m": r.string.iter().map(|w| w.peak_error).collect::<Vec<_>>(),
        },
        "max_abs_residual_unmasked": {"r1": r.max_residual[0], "r2": r.max_residual[1]},
        "diverged": r.mission.diverged,
        "faults": faults,
        "thresholds": run.thresholds,
        "lateral_control": run.lateral,
        "energy_balance": energy,
        "parameters": parameters,
    })
}

/// Writes every scenario output into `dir` (staged, then moved into place).
pub fn write_scenario(r: &ScenarioResult, dir: &Path, with_plots: bool) -> Result<PathBuf> {
    write_scenario_with(r, dir, with_plots, serde_json::Map::new())
}

/// [`write_scenario`] with `extra` keys set in `summary.json` (replacing
/// any of the same name): a campaign replay's `scenario` and `replay`.
pub fn write_scenario_with(
    r: &ScenarioResult,
    dir: &Path,
    with_plots: bool,
    extra: serde_json::Map<String, serde_json::Value>,
) -> Result<PathBuf> {
    let out = OutputDir::create(dir)?;
    out.write("timeseries.csv", &timeseries_csv(r)?)?;
    let mut summary = summary_json(r);
    if let Some(obj) = summary.as_object_mut() {
        obj.extend(extra);
    }
    let summary =
        serde_json::to_vec_pretty(&summary).map_err(|e| Error::json("summary.json", e))?;
    out.write("summary.json", &summary)?;
    if with_plots {
        plots::scenario_plots(r, &out)?;
    }
    out.commit()
}
