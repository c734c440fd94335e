//! `campaign run` outputs besides the streamed CSVs: `summary.json`,
//! `summary.csv`, SVG plots and a self-contained `report.html`.

use super::{csv_number, OutputDir};
use crate::bondgraph::FaultSignatureMatrix;
use crate::campaign::summary::{Detection, PolicySummary};
use crate::campaign::{CampaignResult, CampaignSpec};
use crate::reconfig::ReconfigurationPolicy;
use crate::{Error, Result};
use plotters::prelude::*;
use serde_json::{json, Value};

/// The campaign's `summary.json` (keys: docs/interface.md).
pub fn summary_json(spec: &CampaignSpec, r: &CampaignResult, shard: (u64, u64)) -> Value {
    let mut policies = serde_json::Map::new();
    for (p, s) in &r.policies {
        policies.insert(
            p.name().to_string(),
            serde_json::to_value(s).expect("serialisable"),
        );
    }
    let n = r.runs.end - r.runs.start;
    json!({
        "schema_version": 1,
        "campaign": spec.name,
        "seed": spec.seed,
        "runs": n,
        "campaign_runs": spec.runs,
        "run_range": [r.runs.start, r.runs.end],
        "campaign_sha256": spec.sha256,
        "shard": {"k": shard.0, "n": shard.1},
        "backend": {"kind": r.backend_kind, "adapter": r.adapter},
        "horizon_s": spec.duration,
        "dt_s": spec.dt,
        "diag_period_s": spec.diag_period,
        "thresholds": spec.thresholds,
        "mission": spec.criteria,
        "noise": {"current_std_a": spec.noise.current_std_a, "speed_std_rad_s": spec.noise.speed_std_rad_s},
        "lateral_control": spec.lateral,
        "seconds": r.seconds,
        "policies": policies,
    })
}

fn push(
    rows: &mut Vec<[String; 6]>,
    policy: &str,
    metric: &str,
    est: f64,
    lo: f64,
    hi: f64,
    n: u64,
) {
    rows.push([
        policy.to_string(),
        metric.to_string(),
        csv_number(est),
        csv_number(lo),
        csv_number(hi),
        n.to_string(),
    ]);
}

/// `summary.csv`: `policy, metric, estimate, ci_low, ci_high, n`.
pub fn summary_csv(r: &CampaignResult) -> Result<Vec<u8>> {
    let nan = f64::NAN;
    let mut rows = Vec::new();
    for (p, s) in &r.policies {
        let name = p.name();
        let valid = s.success.n;
        push(
            &mut rows,
            name,
            "success",
            s.success.rate,
            s.success.ci_low,
            s.success.ci_high,
            valid,
        );
        for (o, k) in &s.outcomes {
            let w = crate::campaign::stats::wilson(*k, s.runs, crate::campaign::stats::Z95);
            push(
                &mut rows,
                name,
                &format!("outcome.{o}"),
                w.rate,
                w.ci_low,
                w.ci_high,
                s.runs,
            );
        }
        let pr = &s.progress_ratio;
        push(
            &mut rows,
            name,
            "progress_ratio.mean",
            pr.mean,
            nan,
            nan,
            pr.n,
        );
        push(
            &mut rows,
            name,
            "progress_ratio.p05",
            pr.p05,
            nan,
            nan,
            pr.n,
        );
        push(
            &mut rows,
            name,
            "progress_ratio.p50",
            pr.p50,
            nan,
            nan,
            pr.n,
        );
        push(
            &mut rows,
            name,
            "progress_ratio.p95",
            pr.p95,
            nan,
            nan,
            pr.n,
        );
        let d = &s.detection;
        push(
            &mut rows,
            name,
            "detection.rate",
            d.rate,
            d.ci_low,
            d.ci_high,
            d.injected,
        );
        push(
            &mut rows,
            name,
            "detection.mean_delay_s",
            d.mean_delay_s,
            nan,
            nan,
            d.detected,
        );
        let fa = &s.false_alarm;
        push(
            &mut rows,
            name,
            "false_alarm",
            fa.rate,
            fa.ci_low,
            fa.ci_high,
            fa.n,
        );
        for (c, d) in &s.coverage {
            if d.injected > 0 {
                push(
                    &mut rows,
                    name,
                    &format!("coverage.{c}.rate"),
                    d.rate,
                    d.ci_low,
                    d.ci_high,
                    d.injected,
                );
                push(
                    &mut rows,
                    name,
                    &format!("coverage.{c}.mean_delay_s"),
                    d.mean_delay_s,
                    nan,
                    nan,
                    d.detected,
                );
            }
        }
        if let Some(pp) = &s.paired_vs_paper {
            push(
                &mut rows,
                name,
                "paired_vs_paper.difference",
                pp.difference,
                pp.ci_low,
                pp.ci_high,
                pp.n,
            );
            push(
                &mut rows,
                name,
                "paired_vs_paper.mcnemar_p",
                pp.mcnemar_p,
                nan,
                nan,
                pp.n,
            );
        }
    }
    let mut w = csv::Writer::from_writer(Vec::new());
    let err = |e: csv::Error| Error::Other(format!("summary.csv: {e}"));
    w.write_record(["policy", "metric", "estimate", "ci_low", "ci_high", "n"])
        .map_err(err)?;
    for r in rows {
        w.write_record(r).map_err(err)?;
    }
    w.into_inner()
        .map_err(|e| Error::Other(format!("summary.csv: {e}")))
}

fn plot_err(e: impl std::fmt::Display) -> Error {
    Error::Other(format!("plot: {e}"))
}

/// One point and interval per category: `(category, low, point, high)`.
fn interval_chart(
    title: &str,
    y_desc: &str,
    names: &[&str],
    y_max: f64,
    items: &[(usize, f64, f64, f64)],
    color: RGBColor,
    width: u32,
) -> Result<String> {
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (width, 390)).into_drawing_area();
        root.fill(&WHITE).map_err(plot_err)?;
        let n = names.len().max(1);
        let mut c = ChartBuilder::on(&root)
            .caption(title, ("sans-serif", 18))
            .margin(14)
            .x_label_area_size(40)
            .y_label_area_size(60)
            .build_cartesian_2d(-0.5f64..(n as f64 - 0.5), 0f64..y_max)
            .map_err(plot_err)?;
        c.configure_mesh()
            .x_labels(n)
            .x_label_formatter(&|x| {
                let k = x.round();
                if (x - k).abs() < 1e-6 && k >= 0.0 && (k as usize) < names.len() {
                    names[k as usize].to_string()
                } else {
                    String::new()
                }
            })
            .y_desc(y_desc)
            .disable_x_mesh()
            .draw()
            .map_err(plot_err)?;
        for &(k, lo, mid, hi) in items {
            let x = k as f64;
            c.draw_series(std::iter::once(PathElement::new(
                vec![(x, lo), (x, hi)],
                color.stroke_width(3),
            )))
            .map_err(plot_err)?;
            c.draw_series(std::iter::once(Circle::new((x, mid), 5, color.filled())))
                .map_err(plot_err)?;
        }
        root.present().map_err(plot_err)?;
    }
    Ok(svg)
}

/// Success rate per policy with its Wilson interval.
pub fn success_svg(r: &CampaignResult) -> Result<String> {
    let names: Vec<&str> = r.policies.iter().map(|(p, _)| p.name()).collect();
    let items: Vec<_> = r
        .policies
        .iter()
        .enumerate()
        .map(|(k, (_, s))| (k, s.success.ci_low, s.success.rate, s.success.ci_high))
        .collect();
    interval_chart(
        "Mission success per policy (95 % Wilson interval)",
        "success rate",
        &names,
        1.05,
        &items,
        RGBColor(31, 119, 180),
        720,
    )
}

/// Histograms of the progress ratio, one line per policy.
pub fn progress_svg(r: &CampaignResult) -> Result<String> {
    let charts: Vec<super::plots::Series> = r
        .policies
        .iter()
        .map(|(p, s)| {
            let bins = 40;
            let (lo, hi) = (0.0, 1.1);
            let mut h = vec![0u64; bins];
            for (v, count) in s.progress_sample.weighted() {
                let b = (((v - lo) / (hi - lo)) * bins as f64)
                    .floor()
                    .clamp(0.0, bins as f64 - 1.0) as usize;
                h[b] += count;
            }
            let total = s.progress_sample.len().max(1) as f64;
            let points = h
                .iter()
                .enumerate()
                .flat_map(|(b, &c)| {
                    let x0 = lo + (hi - lo) * b as f64 / bins as f64;
                    let x1 = lo + (hi - lo) * (b + 1) as f64 / bins as f64;
                    [(x0, c as f64 / total), (x1, c as f64 / total)]
                })
                .collect();
            super::plots::Series {
                name: p.name().to_string(),
                points,
                dashed: false,
            }
        })
        .collect();
    super::plots::render(
        &[super::plots::Chart {
            title: "Progress ratio distribution (final leader distance / fault-free)".into(),
            x_label: "progress ratio".into(),
            y_label: "fraction of runs".into(),
            series: charts,
        }],
        900,
        380,
    )
}

/// Detection delay per component: median and 5-95 % range (first policy).
pub fn delays_svg(r: &CampaignResult) -> Result<String> {
    let Some((policy, s)) = r.policies.first() else {
        return Ok(String::new());
    };
    let mut names = Vec::new();
    let mut items = Vec::new();
    let mut y_max = 0.05f64;
    for (k, (c, d)) in s.delays_by_component.iter().enumerate() {
        names.push(c.name());
        if !d.is_empty() {
            let [lo, mid, hi, max] = d.quantiles([0.05, 0.5, 0.95, 1.0]);
            y_max = y_max.max(max * 1.1);
            items.push((k, lo, mid, hi));
        }
    }
    interval_chart(
        &format!(
            "Detection delay per component ({}; median, 5-95 %)",
            policy.name()
        ),
        "delay [s]",
        &names,
        y_max,
        &items,
        RGBColor(214, 39, 40),
        900,
    )
}

fn fmt(x: f64) -> String {
    if x.is_finite() {
        format!("{x:.4}")
    } else {
        "–".into()
    }
}

/// `text` for HTML element content and attribute values: `&`, `<`, `>`,
/// `"` and `'` replaced by their character references.
pub fn html_escape(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    for ch in text.chars() {
        match ch {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&#39;"),
            c => out.push(c),
        }
    }
    out
}

fn coverage_rows(s: &PolicySummary, fsm: &FaultSignatureMatrix) -> String {
    let mut out = String::new();
    // in the order of the paper's Table 1
    for c in crate::faults::Component::ALL.map(|c| c.name()) {
        let Some(d) = s.coverage.get(c) else {
            continue;
        };
        let d: &Detection = d;
        let yes = |b: bool| if b { "yes" } else { "no" };
        let (m, i) = fsm
            .structure(c)
            .map(|(m, i)| (yes(m), yes(i)))
            .unwrap_or(("?", "?"));
        let c = html_escape(c);
        out += &format!(
            "<tr><td>{c}</td><td>{m}</td><td>{i}</td><td>{}</td><td>{}</td><td>{} [{}, {}]</td><td>{}</td><td>{}</td></tr>\n",
            d.injected,
            d.detected,
            fmt(d.rate),
            fmt(d.ci_low),
            fmt(d.ci_high),
            fmt(d.mean_delay_s),
            fmt(d.p95_delay_s)
        );
    }
    out
}

/// A self-contained HTML report (inline SVG, no external assets); `fsm` is
/// the structural prediction set beside the measured detection.
pub fn report_html(
    spec: &CampaignSpec,
    r: &CampaignResult,
    fsm: &FaultSignatureMatrix,
    svgs: &[(&str, &str)],
) -> String {
    let mut policy_rows = String::new();
    for (p, s) in &r.policies {
        let paired = s
            .paired_vs_paper
            .map(|pp| {
                format!(
                    "{} [{}, {}], p = {}",
                    fmt(pp.difference),
                    fmt(pp.ci_low),
                    fmt(pp.ci_high),
                    fmt(pp.mcnemar_p)
                )
            })
            .unwrap_or_else(|| "–".into());
        policy_rows += &format!(
            "<tr><td>{}</td><td>{}</td><td>{} [{}, {}]</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{paired}</td></tr>\n",
            html_escape(p.name()),
            s.runs,
            fmt(s.success.rate),
            fmt(s.success.ci_low),
            fmt(s.success.ci_high),
            s.outcomes["nominal"],
            s.outcomes["degraded"],
            s.outcomes["failed"],
            s.outcomes["diverged"],
            fmt(s.progress_ratio.mean),
            fmt(s.detection.rate),
            s.false_alarm_runs,
        );
    }
    let coverage = r
        .policies
        .iter()
        .map(|(p, s)| {
            format!(
                "<h3>{}</h3><table><tr><th>component</th><th>monitorable</th><th>isolable</th><th>injected</th><th>detected</th><th>rate [95 % CI]</th><th>mean delay [s]</th><th>p95 delay [s]</th></tr>\n{}</table>",
                html_escape(p.name()),
                coverage_rows(s, fsm)
            )
        })
        .collect::<String>();
    let figures: String = svgs
        .iter()
        .map(|(title, svg)| {
            format!(
                "<figure><figcaption>{}</figcaption>{svg}</figure>\n",
                html_escape(title)
            )
        })
        .collect();
    format!(
        r#"<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>platoon campaign: {name}</title>
<style>body{{font-family:sans-serif;max-width:1000px;margin:2em auto;color:#222}}table{{border-collapse:collapse;margin:1em 0}}td,th{{border:1px solid #ccc;padding:3px 8px;text-align:right}}td:first-child,th:first-child{{text-align:left}}figure{{margin:1.5em 0}}figcaption{{font-weight:bold}}</style>
</head><body>
<h1>Campaign {name}</h1>
<p>{description}</p>
<p>runs {lo}..{hi} of {total}, seed {seed}, horizon {horizon} s, dt {dt} s; backend {kind} ({adapter}); {secs:.1} s; campaign sha256 <code>{sha}</code></p>
<h2>Policies</h2>
<table><tr><th>policy</th><th>runs</th><th>success [95 % CI]</th><th>nominal</th><th>degraded</th><th>failed</th><th>diverged</th><th>mean progress</th><th>detection rate</th><th>false-alarm runs</th><th>success − paper [95 % CI], McNemar</th></tr>
{policy_rows}</table>
<h2>Fault coverage per component</h2>
<p>Structural prediction (monitorable, isolable) from the paper's fault signature matrix beside the measured detection.</p>
{coverage}
<h2>Figures</h2>
{figures}
</body></html>
"#,
        // every text from a file or a driver is escaped; numbers are not text
        name = html_escape(&spec.name),
        description = html_escape(&spec.description),
        lo = r.runs.start,
        hi = r.runs.end,
        total = spec.runs,
        seed = spec.seed,
        horizon = spec.duration,
        dt = spec.dt,
        kind = html_escape(r.backend_kind),
        adapter = html_escape(&r.adapter),
        secs = r.seconds,
        sha = html_escape(&spec.sha256),
    )
}

/// Writes `summary.json`, `summary.csv`, the plots and `report.html`
/// (whose coverage tables set `fsm`'s structural prediction beside the
/// measured detection; see [`crate::bondgraph::wheel_fsm`]).
pub fn write_campaign_reports(
    spec: &CampaignSpec,
    r: &CampaignResult,
    shard: (u64, u64),
    fsm: &FaultSignatureMatrix,
    out: &OutputDir,
) -> Result<Value> {
    let summary = summary_json(spec, r, shard);
    out.write(
        "summary.json",
        &serde_json::to_vec_pretty(&summary).map_err(|e| Error::Other(e.to_string()))?,
    )?;
    out.write("summary.csv", &summary_csv(r)?)?;
    let success = success_svg(r)?;
    let progress = progress_svg(r)?;
    let delays = delays_svg(r)?;
    out.write("success.svg", success.as_bytes())?;
    out.write("progress.svg", progress.as_bytes())?;
    out.write("delays.svg", delays.as_bytes())?;
    let html = report_html(
        spec,
        r,
        fsm,
        &[
            ("Success per policy", &success),
            ("Progress ratio", &progress),
            ("Detection delay", &delays),
        ],
    );
    out.write("report.html", html.as_bytes())?;
    write_manifest(spec, r, shard, out)?;
    Ok(summary)
}

/// The name of a campaign output folder's manifest.
pub const MANIFEST: &str = "manifest.json";

/// SHA-256 (lowercase hex) and size in bytes of the file at `path`.
pub fn file_digest(path: &std::path::Path) -> std::io::Result<(String, u64)> {
    use sha2::Digest;
    let mut f = std::fs::File::open(path)?;
    let mut h = sha2::Sha256::new();
    let bytes = std::io::copy(&mut f, &mut h)?;
    Ok((
        h.finalize().iter().map(|b| format!("{b:02x}")).collect(),
        bytes,
    ))
}

/// Writes `manifest.json`, last: the campaign's identity (campaign file
/// SHA-256, seed, run count, shard, run range) and the SHA-256 and size of
/// every other file in the folder, so that `campaign merge` can refuse a
/// shard whose files changed after they were written.
pub fn write_manifest(
    spec: &CampaignSpec,
    r: &CampaignResult,
    shard: (u64, u64),
    out: &OutputDir,
) -> Result<()> {
    let staging = out.staging();
    let read_err = |e| Error::io(format!("reading {}", staging.display()), e);
    let mut names = Vec::new();
    for e in std::fs::read_dir(staging).map_err(read_err)? {
        let e = e.map_err(read_err)?;
        let name = e.file_name().to_string_lossy().into_owned();
        if name == MANIFEST || name == super::LOCK_FILE {
            continue;
        }
        if !e.file_type().map_err(read_err)?.is_file() {
            return Err(Error::Other(format!(
                "{}: unexpected entry {name} in a campaign output",
                staging.display()
            )));
        }
        names.push(name);
    }
    names.sort();
    let mut files = serde_json::Map::new();
    for name in names {
        let p = out.path(&name);
        let (sha, bytes) =
            file_digest(&p).map_err(|e| Error::io(format!("reading {}", p.display()), e))?;
        files.insert(name, json!({"sha256": sha, "bytes": bytes}));
    }
    let manifest = json!({
        "schema_version": 1,
        "campaign": spec.name,
        "campaign_sha256": spec.sha256,
        "seed": spec.seed,
        "campaign_runs": spec.runs,
        "shard": {"k": shard.0, "n": shard.1},
        "run_range": [r.runs.start, r.runs.end],
        "files": files,
    });
    out.write_durable(
        MANIFEST,
        &serde_json::to_vec_pretty(&manifest).map_err(|e| Error::Other(e.to_string()))?,
    )
}
