//! What a worst-case search's result looks like (`campaign search`):
//! `summary.json` (under `search`), `search.svg` (each method's best score
//! against simulations) and `report.html`.

use super::html_escape;
use crate::campaign::replay::replay_command;
use crate::campaign::rows::faults_cell;
use crate::campaign::search::{MethodResult, SearchResult};
use crate::campaign::CampaignSpec;
use crate::reconfig::ReconfigurationPolicy;
use crate::store::{manifest, OutputDir};
use crate::Result;
use serde_json::{json, Value};
use std::path::Path;

/// A score in JSON: a number, or `null` for NaN (a diverged margin) and
/// an infinite score (no run scored).
fn number(x: f64) -> Value {
    if x.is_finite() {
        json!(x)
    } else {
        Value::Null
    }
}

fn method_json(m: &MethodResult, dir: &Path) -> Value {
    let top: Vec<Value> = m
        .top
        .iter()
        .enumerate()
        .map(|(i, f)| {
            json!({
                "rank": i + 1,
                "run": f.run,
                "policy": f.policy.name(),
                "score": number(f.score),
                "event": f.hit,
                "simulation": f.simulation,
                "outcome": f.row.outcome.name(),
                "collision_margin_m": number(f.row.margins.collision_m),
                "lane_margin_m": number(f.row.margins.lane_m),
                "progress_margin": number(f.row.margins.progress),
                "faults": faults_cell(&f.faults),
                "replay": replay_command(dir, f.run, f.policy, None),
            })
        })
        .collect();
    json!({
        "simulations": m.simulations,
        "first_failure": m.first_failure,
        "failures": m.failures,
        "best_score": m.top.first().map(|f| number(f.score)),
        "trace": m.trace.iter().map(|&(n, s)| json!([n, number(s)])).collect::<Vec<_>>(),
        "top": top,
    })
}

/// `summary.json` of a worst-case search whose folder will be `dir`.
pub fn search_summary_json(spec: &CampaignSpec, r: &SearchResult, dir: &Path) -> Value {
    let s = &r.settings;
    let methods: serde_json::Map<String, Value> = r
        .methods
        .iter()
        .map(|m| (m.method.name().to_string(), method_json(m, dir)))
        .collect();
    json!({
        "campaign": spec.name,
        "campaign_sha256": spec.sha256,
        "seed": spec.seed,
        "duration_s": spec.duration,
        "backend": {"kind": r.backend.0, "adapter": r.backend.1},
        "search": {
            "event": s.event.name(),
            "policy": s.policy.map(|k| spec.policies[k].name()),
            "budget": s.budget,
            "top": s.top,
            "seconds": r.seconds,
            "settings": {
                "stage_runs": s.ce.stage_runs, "elite": s.ce.rho,
                "smoothing": s.ce.alpha, "defensive": s.ce.lambda,
            },
            "methods": methods,
        }
    })
}

/// Each method's best score so far against the simulations run.
pub fn search_svg(r: &SearchResult) -> Result<String> {
    let series = r
        .methods
        .iter()
        .map(|m| super::plots::Series {
            name: m.method.name().replace('_', "-"),
            points: m
                .trace
                .iter()
                .map(|&(n, s)| (n as f64, s))
                .filter(|(_, y)| y.is_finite())
                .collect(),
            dashed: false,
        })
        .collect();
    super::plots::render(
        &[super::plots::Chart {
            title: format!(
                "Worst-case search toward {}: the lowest score found against simulations (at or below 0: the event)",
                r.settings.event.name()
            ),
            x_label: "simulations (runs)".into(),
            y_label: "lowest score".into(),
            series,
            vlines: Vec::new(),
        }],
        900,
        420,
    )
}

fn cell(x: f64) -> String {
    if x.is_finite() {
        format!("{x:.4}")
    } else if x.is_nan() {
        "NaN".into()
    } else {
        "–".into()
    }
}

/// `report.html` of a worst-case search: each method's failures and the
/// simulations to its first, its most severe runs with their replay
/// commands, and the plot.
pub fn search_report_html(spec: &CampaignSpec, r: &SearchResult, svg: &str, dir: &Path) -> String {
    let s = &r.settings;
    let mut summary = String::new();
    let mut tops = String::new();
    for m in &r.methods {
        summary += &format!(
            "<tr><td>{}</td><td class=\"num\">{}</td><td class=\"num\">{}</td><td class=\"num\">{}</td><td class=\"num\">{}</td></tr>\n",
            m.method.name(),
            m.simulations,
            m.failures,
            m.first_failure.map_or("none".to_string(), |n| n.to_string()),
            m.top.first().map_or("–".to_string(), |f| cell(f.score)),
        );
        tops += &format!(
            "<h2>Most severe runs: {}</h2>\n<table><tr><th>rank</th><th>run</th><th>policy</th><th>score</th><th>outcome</th><th>faults</th><th>replay</th></tr>\n",
            m.method.name()
        );
        for (i, f) in m.top.iter().enumerate() {
            tops += &format!(
                "<tr><td class=\"num\">{}</td><td class=\"num\">{}</td><td>{}</td><td class=\"num\">{}</td><td>{}</td><td>{}</td><td><code>{}</code></td></tr>\n",
                i + 1,
                f.run,
                html_escape(f.policy.name()),
                cell(f.score),
                f.row.outcome.name(),
                html_escape(&faults_cell(&f.faults)),
                html_escape(&replay_command(dir, f.run, f.policy, None)),
            );
        }
        tops += "</table>\n";
    }
    format!(
        "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"><title>{name}: worst-case search</title>\
<style>body{{font-family:sans-serif;margin:2em;max-width:none}}table{{border-collapse:collapse;margin:1em 0}}td,th{{border:1px solid #ccc;padding:.3em .6em}}td.num{{text-align:right;font-variant-numeric:tabular-nums}}</style></head><body>\n\
<h1>{name}: worst-case search toward {event}</h1>\n\
<p>The cross-entropy method as an optimiser over the fault draws, beside random search (the campaign's own runs), \
each on {budget} runs ({secs:.1} s in all); policy: {policy}. A run's score is its {event} margin \
(docs/campaigns.md, \"Worst-case search\"); at or below 0 it is the event.</p>\n\
<table><tr><th>method</th><th>simulations</th><th>runs at the event</th><th>first at simulation</th><th>lowest score</th></tr>\n{summary}</table>\n\
{svg}\n{tops}</body></html>\n",
        name = html_escape(&spec.name),
        event = s.event.name(),
        budget = s.budget,
        secs = r.seconds,
        policy = s
            .policy
            .map_or("the lowest of the campaign's".to_string(), |k| spec.policies[k].name().to_string()),
    )
}

/// Writes `summary.json`, `search.svg`, `report.html` and the manifest of
/// a search whose rows the folder holds already.
pub fn write_search_reports(spec: &CampaignSpec, r: &SearchResult, out: &OutputDir) -> Result<()> {
    let dir = out.final_dir();
    let summary = search_summary_json(spec, r, dir);
    out.write(
        "summary.json",
        &serde_json::to_vec_pretty(&summary).map_err(|e| crate::Error::json("summary.json", e))?,
    )?;
    let svg = search_svg(r)?;
    out.write("search.svg", svg.as_bytes())?;
    out.write(
        "report.html",
        search_report_html(spec, r, &svg, dir).as_bytes(),
    )?;
    manifest::write(
        out,
        json!({
            "campaign": spec.name,
            "campaign_sha256": spec.sha256,
            "seed": spec.seed,
            "search": r.settings.event.name(),
        }),
    )
}
