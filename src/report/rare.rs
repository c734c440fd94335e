//! What a `[rare]` campaign's result looks like: `summary.json` (under
//! `rare`), `rare.svg` (each policy's estimate against simulations, with its
//! interval) and `report.html`.

use super::html_escape;
use crate::campaign::rare::{Estimate, RareResult};
use crate::campaign::CampaignSpec;
use crate::faults::Component;
use crate::reconfig::ReconfigurationPolicy;
use crate::store::{manifest, OutputDir};
use crate::Result;
use serde_json::{json, Value};

fn estimate_json(e: &Estimate) -> Value {
    json!({
        "estimate": e.estimate,
        "std_error": e.std_error,
        "ci_low": e.ci_low,
        "ci_high": e.ci_high,
        "relative_error": e.relative_error,
        "hits": e.hits,
        "ess": e.ess,
        "runs": e.runs,
    })
}

/// `summary.json` of a `[rare]` campaign.
pub fn rare_summary_json(spec: &CampaignSpec, r: &RareResult) -> Value {
    let policies: serde_json::Map<String, Value> = r
        .policies
        .iter()
        .map(|p| {
            let mut v = estimate_json(&p.estimate);
            let o = v.as_object_mut().expect("an object");
            o.insert("simulations".into(), json!(r.simulations));
            o.insert("diverged".into(), json!(p.diverged));
            o.insert("trusted".into(), json!(p.warning.is_none()));
            o.insert("warning".into(), json!(p.warning));
            o.insert("convergence".into(), json!(p.convergence));
            (p.policy.name().to_string(), v)
        })
        .collect();
    let paired: Vec<Value> = r
        .paired
        .iter()
        .map(|p| {
            let d = &p.difference;
            json!({
                "a": p.a.name(), "b": p.b.name(),
                "difference": d.estimate, "std_error": d.std_error,
                "ci_low": d.ci_low, "ci_high": d.ci_high,
                "discordant": d.hits,
            })
        })
        .collect();
    let q = &r.proposal;
    let stages: Vec<Value> = r
        .stages
        .iter()
        .enumerate()
        .map(|(i, s)| json!({"stage": i + 1, "level": s.level, "runs": s.runs, "hits": s.hits}))
        .collect();
    let ce = spec.rare.as_ref().map(|x| x.ce).unwrap_or_default();
    let adapt_for = spec
        .rare
        .as_ref()
        .and_then(|x| x.adapt_for)
        .map(|k| spec.policies[k].name());
    json!({
        "campaign": spec.name,
        "campaign_sha256": spec.sha256,
        "seed": spec.seed,
        "duration_s": spec.duration,
        "shard": r.shard.map(|(k, n)| json!({"k": k, "n": n})),
        "run_range": [r.final_range.start, r.final_range.end],
        "backend": {"kind": r.backend_kind, "adapter": r.adapter},
        "rare": {
            "event": r.event.name(),
            "method": "importance",
            "relative_error_target": r.target,
            "simulations": r.simulations,
            "simulations_spent": r.simulations_spent(),
            "adaptations": r.adaptations,
            "final_runs": r.final_runs,
            "seconds": r.seconds,
            "settings": {
                "max_runs": spec.rare.as_ref().map(|x| x.max_runs),
                "stage_runs": ce.stage_runs, "max_stages": ce.max_stages, "elite": ce.rho,
                "smoothing": ce.alpha, "defensive": ce.lambda, "policy": adapt_for,
            },
            "stages": stages,
            "adaptation_warning": r.adaptation_warning,
            "proposal": {
                "count": q.count.probs,
                "vehicle": q.vehicle.probs,
                "component": Component::ALL.iter().zip(&q.component.probs)
                    .map(|(c, p)| (c.name().to_string(), json!(p)))
                    .collect::<serde_json::Map<_, _>>(),
                "magnitude_tilt": Component::ALL.iter().zip(&q.magnitude)
                    .map(|(c, t)| (c.name().to_string(), json!(t.theta)))
                    .collect::<serde_json::Map<_, _>>(),
                "onset_tilt": q.onset.theta,
            },
            "order": r.policies.iter().map(|p| p.policy.name()).collect::<Vec<_>>(),
            "policies": policies,
            "paired": paired,
        }
    })
}

/// Each policy's estimate against the simulations run, with its 95 %
/// interval (dashed), from the first chunk of the final stage on.
pub fn rare_svg(r: &RareResult) -> Result<String> {
    let mut series = Vec::new();
    for p in &r.policies {
        let pts = |f: fn(&crate::campaign::rare::ConvergencePoint) -> f64| {
            p.convergence
                .iter()
                .map(|c| (c.simulations as f64, f(c)))
                .filter(|(_, y)| y.is_finite())
                .collect::<Vec<_>>()
        };
        series.push(super::plots::Series {
            name: p.policy.name().to_string(),
            points: pts(|c| c.estimate),
            dashed: false,
        });
        series.push(super::plots::Series {
            name: format!("{} 95 % interval", p.policy.name()),
            points: pts(|c| c.ci_low),
            dashed: true,
        });
        series.push(super::plots::Series {
            name: format!("{} 95 % interval", p.policy.name()),
            points: pts(|c| c.ci_high),
            dashed: true,
        });
    }
    super::plots::render(
        &[super::plots::Chart {
            title: format!(
                "P({}) by importance sampling against simulations (adaptation included)",
                r.event.name()
            ),
            x_label: "simulations (runs)".into(),
            y_label: format!("P({})", r.event.name()),
            series,
            vlines: Vec::new(),
        }],
        900,
        420,
    )
}

fn sci(x: f64) -> String {
    if x.is_finite() {
        format!("{x:.3e}")
    } else {
        "–".into()
    }
}

/// `report.html` of a `[rare]` campaign: the estimates with their
/// intervals and whether to trust them, the paired differences, the
/// adaptation's stages and the convergence plot.
pub fn rare_report_html(spec: &CampaignSpec, r: &RareResult, svg: &str) -> String {
    let mut rows = String::new();
    for p in &r.policies {
        let e = &p.estimate;
        rows += &format!(
            "<tr><td>{}</td><td class=\"num\">{} [{}, {}]</td><td class=\"num\">{}</td><td class=\"num\">{}</td><td class=\"num\">{:.1}</td><td class=\"num\">{}</td><td>{}</td></tr>\n",
            html_escape(p.policy.name()),
            sci(e.estimate),
            sci(e.ci_low),
            sci(e.ci_high),
            if e.relative_error.is_finite() { format!("{:.3}", e.relative_error) } else { "–".into() },
            e.hits,
            e.ess,
            e.runs,
            p.warning.as_deref().map(html_escape).unwrap_or_else(|| "trusted".into()),
        );
    }
    let mut paired = String::new();
    for p in &r.paired {
        let d = &p.difference;
        paired += &format!(
            "<tr><td>{} − {}</td><td class=\"num\">{} [{}, {}]</td><td class=\"num\">{}</td></tr>\n",
            html_escape(p.a.name()),
            html_escape(p.b.name()),
            sci(d.estimate),
            sci(d.ci_low),
            sci(d.ci_high),
            d.hits
        );
    }
    let mut stages = String::new();
    for (i, s) in r.stages.iter().enumerate() {
        stages += &format!(
            "<tr><td class=\"num\">{}</td><td class=\"num\">{:.4}</td><td class=\"num\">{}</td><td class=\"num\">{}</td></tr>\n",
            i + 1,
            s.level,
            s.runs,
            s.hits
        );
    }
    format!(
        "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"><title>{name}: P({event})</title>\
<style>body{{font-family:sans-serif;margin:2em;max-width:none}}table{{border-collapse:collapse;margin:1em 0}}td,th{{border:1px solid #ccc;padding:.3em .6em}}td.num{{text-align:right;font-variant-numeric:tabular-nums}}</style></head><body>\n\
<h1>{name}: probability of {event} per policy</h1>\n\
<p>Importance sampling over the fault draws, adapted by the cross-entropy method: {stages_n} adaptation stages, \
then {final_runs} final runs{scope}; {sims} simulations in all ({secs:.1} s). Target relative error {target}. \
An estimate is trusted when it has at least 30 hits and an effective sample size of at least 30 and met the target \
(docs/campaigns.md, \"Rare failures\").</p>\n\
{adaptation}<table><tr><th>policy</th><th>P({event}) [95 % CI]</th><th>relative error</th><th>hits</th><th>ESS</th><th>final runs</th><th>trust</th></tr>\n{rows}</table>\n\
<h2>Paired differences (common draws)</h2>\n<table><tr><th>policies</th><th>difference [95 % CI]</th><th>discordant runs</th></tr>\n{paired}</table>\n\
<h2>Convergence</h2>\n{svg}\n\
<h2>Adaptation stages</h2>\n<table><tr><th>stage</th><th>level (score quantile)</th><th>runs</th><th>hits</th></tr>\n{stages}</table>\n\
</body></html>\n",
        name = html_escape(&spec.name),
        event = r.event.name(),
        scope = html_escape(&r.scope()),
        stages_n = r.stages.len(),
        final_runs = r.final_runs,
        sims = r.simulations,
        secs = r.seconds,
        target = r.target,
        adaptation = r
            .adaptation_warning
            .as_deref()
            .map(|w| format!("<p><strong>Warning</strong>: {}</p>\n", html_escape(w)))
            .unwrap_or_default(),
    )
}

/// Writes `summary.json`, `rare.svg`, `report.html` and the manifest.
pub fn write_rare_reports(spec: &CampaignSpec, r: &RareResult, out: &OutputDir) -> Result<()> {
    let summary = rare_summary_json(spec, r);
    out.write(
        "summary.json",
        &serde_json::to_vec_pretty(&summary).map_err(|e| crate::Error::json("summary.json", e))?,
    )?;
    let svg = rare_svg(r)?;
    out.write("rare.svg", svg.as_bytes())?;
    out.write("report.html", rare_report_html(spec, r, &svg).as_bytes())?;
    manifest::write(
        out,
        json!({
            "campaign": spec.name,
            "campaign_sha256": spec.sha256,
            "seed": spec.seed,
            "rare": r.event.name(),
            "shard": r.shard.map(|(k, n)| [k, n]),
            "run_range": [r.final_range.start, r.final_range.end],
        }),
    )
}
