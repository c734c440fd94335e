//! `campaign run` outputs besides the streamed CSVs: `summary.json`,
//! `summary.csv`, SVG plots and a self-contained `report.html`.

use super::html_escape;
use crate::bondgraph::FaultSignatureMatrix;
use crate::campaign::summary::{Detection, PolicySummary};
use crate::campaign::{CampaignResult, CampaignSpec};
use crate::reconfig::ReconfigurationPolicy;
use crate::store::{csv_number, manifest, OutputDir};
use crate::{Error, Result};
use plotters::prelude::*;
use serde_json::{json, Value};

/// The campaign's `summary.json` (keys: docs/interface.md).
pub fn summary_json(spec: &CampaignSpec, r: &CampaignResult, shard: (u64, u64)) -> Value {
    let policies_json = |policies: &[(crate::reconfig::Policy, PolicySummary)]| {
        let mut m = serde_json::Map::new();
        for (p, s) in policies {
            m.insert(
                p.name().to_string(),
                serde_json::to_value(s).expect("serialisable"),
            );
        }
        Value::Object(m)
    };
    let policies = policies_json(&r.policies);
    let n = r.runs.end - r.runs.start;
    let mut v = json!({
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
        "twins": r.twins(),
        "warnings": r.warnings(spec),
        "policies": policies,
    });
    if let Some(sw) = &spec.sweep {
        // a sweep: the per-point blocks; the top-level `policies` and
        // settings are those of the file without its [sweep] only where no
        // point changes them, so they are replaced by the points
        let o = v.as_object_mut().expect("an object");
        o.remove("policies");
        o.insert(
            "sweep".into(),
            json!({
                "mode": sw.mode.name(),
                "keys": sw.keys.iter().map(|k| k.name.as_str()).collect::<Vec<_>>(),
            }),
        );
        o.insert(
            "points".into(),
            Value::Array(
                r.points
                    .iter()
                    .enumerate()
                    .map(|(p, pol)| {
                        json!({
                            "point": p,
                            "values": sw.values_json(p),
                            "twins": pol.first().map(|(_, s)| s.twins).unwrap_or_default(),
                            "policies": policies_json(pol),
                        })
                    })
                    .collect(),
            ),
        );
    }
    if let Some(roc) = &r.roc {
        v["roc"] = serde_json::to_value(roc).expect("serialisable");
    }
    if spec.sweep.is_none() {
        if let Some(d) = &r.detectability {
            add_detectability(&mut v, d);
        }
    } else if let Some(Value::Array(points)) = v.get_mut("points") {
        for (p, d) in points.iter_mut().zip(&r.points_detectability) {
            if let Some(d) = d {
                add_detectability(p, d);
            }
        }
    }
    v
}

/// `v`'s `detectability` block (`v`: the summary, or a sweep's point), and
/// beside each coverage entry of a component of `v`'s `policies` (and of
/// its threshold ROC's levels, against the level's thresholds) its
/// `excitation`: `{peak_ratio, fault_free_ratio, revealed, verdict}`.
fn add_detectability(v: &mut Value, d: &crate::campaign::detectability::Detectability) {
    let mut block = serde_json::to_value(d).expect("serialisable");
    block["profile"] = "abrupt".into();
    if let Some(Value::Object(policies)) = v.get_mut("policies") {
        for s in policies.values_mut() {
            let Some(Value::Object(cov)) = s.get_mut("coverage") else {
                continue;
            };
            for (c, entry) in cov.iter_mut() {
                if let Some(e) = d.get(c) {
                    entry["excitation"] =
                        serde_json::to_value(e.at_scale(1.0)).expect("serialisable");
                }
            }
        }
    }
    // a threshold ROC's levels: the figures against their scaled thresholds
    if let Some(Value::Array(policies)) = v.pointer_mut("/roc/policies") {
        for p in policies {
            let Some(Value::Array(levels)) = p.get_mut("levels") else {
                continue;
            };
            for l in levels {
                let scale = l["scale"].as_f64().unwrap_or(1.0);
                let Some(Value::Object(cov)) = l.get_mut("coverage") else {
                    continue;
                };
                for (c, entry) in cov.iter_mut() {
                    if let Some(e) = d.get(c) {
                        entry["excitation"] =
                            serde_json::to_value(e.at_scale(scale)).expect("serialisable");
                    }
                }
            }
        }
    }
    v["detectability"] = block;
}

/// `points.csv` of a sweep: `point`, then a column per swept key (a
/// `[lo, hi]` key as `key.lo` and `key.hi`).
pub fn points_csv(sweep: &crate::campaign::spec::CampaignSweep) -> Result<Vec<u8>> {
    let mut w = csv::Writer::from_writer(Vec::new());
    let err = |e: csv::Error| Error::csv("points.csv", e);
    w.write_record(sweep.columns()).map_err(err)?;
    for p in 0..sweep.points.len() {
        w.write_record(sweep.record(p)).map_err(err)?;
    }
    w.into_inner()
        .map_err(|e| Error::io("points.csv", e.into_error()))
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

/// `summary.csv`: `policy, metric, estimate, ci_low, ci_high, n` (a
/// sweep's: `point` first, the rows of every point in point order).
pub fn summary_csv(r: &CampaignResult) -> Result<Vec<u8>> {
    let mut w = csv::Writer::from_writer(Vec::new());
    let err = |e: csv::Error| Error::csv("summary.csv", e);
    let header = ["policy", "metric", "estimate", "ci_low", "ci_high", "n"];
    if r.points.is_empty() {
        w.write_record(header).map_err(err)?;
        for row in summary_rows(&r.policies) {
            w.write_record(row).map_err(err)?;
        }
    } else {
        w.write_record(std::iter::once("point").chain(header))
            .map_err(err)?;
        for (p, policies) in r.points.iter().enumerate() {
            for row in summary_rows(policies) {
                w.write_record(std::iter::once(p.to_string()).chain(row))
                    .map_err(err)?;
            }
        }
    }
    w.into_inner()
        .map_err(|e| Error::io("summary.csv", e.into_error()))
}

fn summary_rows(policies: &[(crate::reconfig::Policy, PolicySummary)]) -> Vec<[String; 6]> {
    let nan = f64::NAN;
    let mut rows = Vec::new();
    for (p, s) in policies {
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
        for o in s.outcomes.keys() {
            let w = s.outcome_share(o);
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
        let m = &s.margins;
        for (key, stats) in [
            ("collision_m", &m.collision_m),
            ("lane_m", &m.lane_m),
            ("progress", &m.progress),
        ] {
            for (q, x) in [("min", stats.min), ("p05", stats.distribution.p05)] {
                let metric = format!("margins.{key}.{q}");
                push(&mut rows, name, &metric, x, nan, nan, stats.distribution.n);
            }
        }
        let st = &s.string;
        for (key, stats) in [
            ("max_spacing_error_m", &st.max_spacing_error_m),
            ("amplification", &st.amplification),
            ("min_ttc_s", &st.min_ttc_s),
            ("speed_undershoot_m_s", &st.speed_undershoot_m_s),
            ("speed_overshoot_m_s", &st.speed_overshoot_m_s),
        ] {
            for (q, x) in [("p50", stats.distribution.p50), ("extreme", stats.extreme)] {
                let metric = format!("string.{key}.{q}");
                push(&mut rows, name, &metric, x, nan, nan, stats.distribution.n);
            }
        }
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
        let af = &s.attributable_failure;
        push(
            &mut rows,
            name,
            "attributable_failure",
            af.rate,
            af.ci_low,
            af.ci_high,
            af.n,
        );
        let t = s.twin_failure();
        push(
            &mut rows,
            name,
            "twin.failed",
            t.rate,
            t.ci_low,
            t.ci_high,
            t.n,
        );
        for (other, pp) in &s.attributable_vs {
            push(
                &mut rows,
                name,
                &format!("attributable_vs.{other}.difference"),
                pp.difference,
                pp.ci_low,
                pp.ci_high,
                pp.n,
            );
            push(
                &mut rows,
                name,
                &format!("attributable_vs.{other}.mcnemar_p"),
                pp.mcnemar_p,
                nan,
                nan,
                pp.n,
            );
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
    rows
}

/// The policies of one result (a plain campaign's, or a sweep point's).
type Pols = [(crate::reconfig::Policy, PolicySummary)];

fn plot_err(e: impl std::fmt::Display) -> Error {
    Error::plot("plot", e)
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
pub fn success_svg(pols: &Pols, label: &str) -> Result<String> {
    let names: Vec<&str> = pols.iter().map(|(p, _)| p.name()).collect();
    let items: Vec<_> = pols
        .iter()
        .enumerate()
        .map(|(k, (_, s))| (k, s.success.ci_low, s.success.rate, s.success.ci_high))
        .collect();
    interval_chart(
        &format!("Mission success per policy (95 % Wilson interval){label}"),
        "success rate",
        &names,
        1.05,
        &items,
        RGBColor(31, 119, 180),
        720,
    )
}

/// A histogram chart of one sample per policy (one line each, the
/// fraction of the policy's runs per bin), over the range the data spans
/// (every policy's smallest to largest finite value); `vlines` marked.
fn histogram_chart<'a>(
    samples: impl Iterator<Item = (crate::reconfig::Policy, &'a crate::campaign::stats::Sample)> + Clone,
    title: String,
    x_label: &str,
    vlines: Vec<super::plots::VLine>,
) -> super::plots::Chart {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for (_, sample) in samples.clone() {
        for (v, _) in sample.weighted() {
            if v.is_finite() {
                lo = lo.min(v);
                hi = hi.max(v);
            }
        }
    }
    if !lo.is_finite() {
        (lo, hi) = (0.0, 1.0);
    }
    // the marked values in view (a margin's failure boundary, even when
    // no run came near it)
    for v in &vlines {
        (lo, hi) = (lo.min(v.x), hi.max(v.x));
    }
    if hi - lo < 1e-9 {
        (lo, hi) = (lo - 0.005, hi + 0.005);
    }
    let bins = 40;
    let series = samples
        .map(|(p, sample)| {
            let mut h = vec![0u64; bins];
            for (v, count) in sample.weighted() {
                if !v.is_finite() {
                    continue;
                }
                let b = (((v - lo) / (hi - lo)) * bins as f64)
                    .floor()
                    .clamp(0.0, bins as f64 - 1.0) as usize;
                h[b] += count;
            }
            let total = sample.len().max(1) as f64;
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
    super::plots::Chart {
        title,
        x_label: x_label.into(),
        y_label: "fraction of runs".into(),
        series,
        vlines,
    }
}

/// Histograms of the progress ratio, one line per policy.
pub fn progress_svg(pols: &Pols, label: &str) -> Result<String> {
    super::plots::render(
        &[histogram_chart(
            pols.iter().map(|(p, s)| (*p, &s.progress_sample)),
            format!("Progress ratio (final leader distance / fault-free){label}"),
            "progress ratio",
            Vec::new(),
        )],
        900,
        380,
    )
}

/// Histograms of the collision and lane margins, one line per policy, the
/// failure boundary (0) marked: how close the runs came to each failure.
pub fn margins_svg(pols: &Pols, label: &str) -> Result<String> {
    let chart = |k: usize, title: &str, x_label: &str| {
        histogram_chart(
            pols.iter().map(move |(p, s)| (*p, &s.margin_samples[k])),
            format!("{title}{label}"),
            x_label,
            vec![super::plots::VLine {
                x: 0.0,
                label: "failure".into(),
                color: RGBColor(214, 39, 40),
                kind: "failure boundary (0)",
            }],
        )
    };
    super::plots::render(
        &[
            chart(
                0,
                "Collision margin (smallest footprint separation)",
                "collision margin [m]",
            ),
            chart(
                1,
                "Lane margin (smallest distance to the lane's edge)",
                "lane margin [m]",
            ),
        ],
        900,
        380,
    )
}

/// The mean peak spacing error of each vehicle against its place in the
/// platoon, one line per policy: a string-stable platoon's errors shrink
/// down it.
pub fn spacing_svg(pols: &Pols, label: &str) -> Result<String> {
    let series = pols
        .iter()
        .map(|(p, s)| super::plots::Series {
            name: p.name().to_string(),
            points: s
                .string
                .spacing_error_by_vehicle_m
                .iter()
                .enumerate()
                .map(|(v, &e)| ((v + 1) as f64, e))
                .collect(),
            dashed: false,
        })
        .collect();
    super::plots::render(
        &[super::plots::Chart {
            title: format!("Peak spacing error by vehicle (mean over the runs){label}"),
            x_label: "vehicle (1: the leader)".into(),
            y_label: "peak |s - s_ref| [m]".into(),
            series,
            vlines: Vec::new(),
        }],
        900,
        380,
    )
}

/// Detection delay per component and policy on a log axis: median and
/// 5-95 % range; a cross where a policy detected none of the component's
/// injected faults. Delays shorter than `floor` [s] are drawn at `floor`.
pub fn delays_svg(pols: &Pols, floor: f64, label: &str) -> Result<String> {
    use super::plots::{color, legend_strip, LegendItem, Line, Marker, LEGEND_WIDTH};
    // the components injected under any policy
    let comps: Vec<usize> = (0..crate::faults::Component::ALL.len())
        .filter(|&c| {
            pols.iter().any(|(_, s)| {
                s.coverage
                    .get(crate::faults::Component::ALL[c].name())
                    .is_some_and(|d| d.injected > 0)
            })
        })
        .collect();
    let names: Vec<&str> = comps
        .iter()
        .map(|&c| crate::faults::Component::ALL[c].name())
        .collect();
    let np = pols.len().max(1);
    let mut y_max = floor * 10.0;
    for (_, s) in pols {
        for &c in &comps {
            let d = &s.delays_by_component[c].1;
            if !d.is_empty() {
                y_max = y_max.max(d.quantile(1.0) * 2.0);
            }
        }
    }
    let (width, height) = (960u32, 420u32);
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (width, height)).into_drawing_area();
        root.fill(&WHITE).map_err(plot_err)?;
        let (area, legend) = root.split_horizontally(width - LEGEND_WIDTH);
        let n = names.len().max(1);
        let mut c = ChartBuilder::on(&area)
            .caption(
                format!("Detection delay per component (median, 5-95 %){label}"),
                ("sans-serif", 18),
            )
            .margin(14)
            .x_label_area_size(40)
            .y_label_area_size(70)
            .build_cartesian_2d(-0.5f64..(n as f64 - 0.5), (floor..y_max).log_scale())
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
            .y_desc("delay [s] (log)")
            .disable_x_mesh()
            .draw()
            .map_err(plot_err)?;
        let clamp = |v: f64| v.max(floor);
        for (p, (_, s)) in pols.iter().enumerate() {
            let col = color(p);
            let dx = (p as f64 - (np as f64 - 1.0) / 2.0) * 0.7 / np as f64;
            for (k, &ci) in comps.iter().enumerate() {
                let x = k as f64 + dx;
                let d = &s.delays_by_component[ci].1;
                let injected = s
                    .coverage
                    .get(crate::faults::Component::ALL[ci].name())
                    .map_or(0, |d| d.injected);
                if d.is_empty() {
                    if injected > 0 {
                        c.draw_series(std::iter::once(Cross::new(
                            (x, floor * 1.3),
                            6,
                            col.stroke_width(2),
                        )))
                        .map_err(plot_err)?;
                    }
                    continue;
                }
                let [lo, mid, hi] = d.quantiles([0.05, 0.5, 0.95]);
                c.draw_series(std::iter::once(PathElement::new(
                    vec![(x, clamp(lo)), (x, clamp(hi))],
                    col.stroke_width(3),
                )))
                .map_err(plot_err)?;
                c.draw_series(std::iter::once(Circle::new(
                    (x, clamp(mid)),
                    4,
                    col.filled(),
                )))
                .map_err(plot_err)?;
            }
        }
        let mut items: Vec<LegendItem> = pols
            .iter()
            .enumerate()
            .map(|(k, (p, _))| LegendItem::new(p.name(), color(k), Line::Solid, Marker::Dot))
            .collect();
        items.push(LegendItem::new(
            "none detected",
            RGBColor(60, 60, 60),
            Line::None,
            Marker::Cross,
        ));
        legend_strip(&legend, &items)?;
        root.present().map_err(plot_err)?;
    }
    Ok(svg)
}

/// The forest plot: each policy's success minus the paper policy's on the
/// same draws, with its 95 % interval (`None` without `paper` or another policy).
pub fn paired_svg(pols: &Pols, label: &str) -> Result<Option<String>> {
    let items: Vec<(&str, crate::campaign::stats::Paired)> = pols
        .iter()
        .filter_map(|(p, s)| s.paired_vs_paper.map(|pp| (p.name(), pp)))
        .filter(|(_, pp)| pp.difference.is_finite())
        .collect();
    if items.is_empty() {
        return Ok(None);
    }
    let (mut lo, mut hi) = (0.0f64, 0.0f64);
    for (_, pp) in &items {
        for v in [pp.ci_low, pp.ci_high, pp.difference] {
            if v.is_finite() {
                lo = lo.min(v);
                hi = hi.max(v);
            }
        }
    }
    let pad = ((hi - lo) * 0.08).max(0.02);
    let (lo, hi) = ((lo - pad).max(-1.0), (hi + pad).min(1.0));
    let n = items.len();
    let names: Vec<&str> = items.iter().map(|(n, _)| *n).collect();
    let mut svg = String::new();
    {
        let root =
            SVGBackend::with_string(&mut svg, (900, 110 + 50 * n as u32)).into_drawing_area();
        root.fill(&WHITE).map_err(plot_err)?;
        let mut c = ChartBuilder::on(&root)
            .caption(
                format!("Success difference against paper (paired, 95 % CI){label}"),
                ("sans-serif", 18),
            )
            .margin(14)
            .x_label_area_size(40)
            .y_label_area_size(140)
            .build_cartesian_2d(lo..hi, -0.5f64..(n as f64 - 0.5))
            .map_err(plot_err)?;
        c.configure_mesh()
            .y_labels(n)
            .y_label_formatter(&|y| {
                let k = y.round();
                if (y - k).abs() < 1e-6 && k >= 0.0 && (k as usize) < names.len() {
                    names[names.len() - 1 - k as usize].to_string()
                } else {
                    String::new()
                }
            })
            .x_desc("success rate minus paper's")
            .disable_y_mesh()
            .draw()
            .map_err(plot_err)?;
        c.draw_series(DashedLineSeries::new(
            vec![(0.0, -0.5), (0.0, n as f64 - 0.5)],
            5,
            4,
            BLACK.mix(0.6).stroke_width(1),
        ))
        .map_err(plot_err)?;
        for (k, (_, pp)) in items.iter().enumerate() {
            let y = (n - 1 - k) as f64;
            let col = super::plots::color(k + 1);
            c.draw_series(std::iter::once(PathElement::new(
                vec![(pp.ci_low, y), (pp.ci_high, y)],
                col.stroke_width(3),
            )))
            .map_err(plot_err)?;
            c.draw_series(std::iter::once(Circle::new(
                (pp.difference, y),
                6,
                col.filled(),
            )))
            .map_err(plot_err)?;
        }
        root.present().map_err(plot_err)?;
    }
    Ok(Some(svg))
}

/// Success and detection against each injected component's fault magnitude
/// and onset time, binned, with 95 % Wilson intervals: a row of two panels
/// per component; per bin a marker and interval per policy's success
/// (filled shapes) and detection (a ring; one when every policy's bins are
/// the same), side by side within the bin, not joined (bins are not a
/// curve); the bin's number of faults printed above it. `None` without
/// faults.
pub fn fault_params_svg(pols: &Pols, label: &str) -> Result<Option<String>> {
    use super::plots::{color, draw_marker, legend_strip, marker, LegendItem, Line, Marker};
    use crate::campaign::summary::FaultBin;
    let Some((_, first)) = pols.first() else {
        return Ok(None);
    };
    let comps: Vec<&'static str> = first.by_fault.keys().copied().collect();
    if comps.is_empty() {
        return Ok(None);
    }
    let same_detection = pols.iter().all(|(_, s)| {
        comps.iter().all(|c| {
            let key = |b: &Option<&crate::campaign::summary::FaultBins>| {
                b.map(|b| {
                    b.magnitude
                        .iter()
                        .chain(&b.onset_s)
                        .map(|x| (x.faults, x.detected))
                        .collect::<Vec<_>>()
                })
            };
            key(&s.by_fault.get(c)) == key(&first.by_fault.get(c))
        })
    });
    // the series of a bin, left to right: success per policy, then
    // detection (one, or per policy)
    let np = pols.len();
    let nseries = np + if same_detection { 1 } else { np };
    let (width, row_h, legend_w) = (1000u32, 290u32, 210u32);
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (width, 40 + row_h * comps.len() as u32))
            .into_drawing_area();
        root.fill(&WHITE).map_err(plot_err)?;
        let (title, body) = root.split_vertically(40);
        title
            .draw(&Text::new(
                format!("Success and detection against the fault (95 % Wilson intervals){label}"),
                (14, 12),
                ("sans-serif", 18).into_font(),
            ))
            .map_err(plot_err)?;
        let (plots, legend) = body.split_horizontally(width - legend_w);
        let panels = plots.split_evenly((comps.len(), 2));
        for (i, comp) in comps.iter().enumerate() {
            for axis in 0..2 {
                let area = &panels[2 * i + axis];
                let bins_of = |s: &PolicySummary| -> Vec<FaultBin> {
                    s.by_fault
                        .get(comp)
                        .map(|b| {
                            if axis == 0 {
                                b.magnitude.clone()
                            } else {
                                b.onset_s.clone()
                            }
                        })
                        .unwrap_or_default()
                };
                let b0 = bins_of(first);
                let (x0, x1) = match (b0.first(), b0.last()) {
                    (Some(a), Some(b)) if b.hi > a.lo => (a.lo, b.hi),
                    (Some(a), _) => (a.lo - 0.5, a.lo + 0.5),
                    _ => (0.0, 1.0),
                };
                let what = if axis == 0 {
                    "fault magnitude d"
                } else {
                    "fault onset [s]"
                };
                let mut c = ChartBuilder::on(area)
                    .caption(format!("{comp}: against {what}"), ("sans-serif", 15))
                    .margin(8)
                    .x_label_area_size(42)
                    .y_label_area_size(52)
                    .build_cartesian_2d(x0..x1, 0f64..1.12)
                    .map_err(plot_err)?;
                let span = x1 - x0;
                c.configure_mesh()
                    .x_labels(6)
                    .y_labels(6)
                    .x_desc(what)
                    .y_desc("rate (95 % CI)")
                    .x_label_formatter(&|x| super::plots::tick(*x, span))
                    .y_label_formatter(&|y| {
                        if *y > 1.0 + 1e-9 {
                            String::new()
                        } else {
                            super::plots::tick(*y, 1.0)
                        }
                    })
                    .light_line_style(WHITE.mix(0.0))
                    .draw()
                    .map_err(plot_err)?;
                // the bin boundaries, light
                for b in &b0 {
                    if b.lo > x0 {
                        c.draw_series(std::iter::once(PathElement::new(
                            vec![(b.lo, 0.0), (b.lo, 1.0)],
                            RGBColor(210, 210, 210).stroke_width(1),
                        )))
                        .map_err(plot_err)?;
                    }
                    if b.faults > 0 {
                        let x = if b.hi > b.lo {
                            0.5 * (b.lo + b.hi)
                        } else {
                            b.lo
                        };
                        c.draw_series(std::iter::once(Text::new(
                            format!("n={}", b.faults),
                            (x, 1.1),
                            ("sans-serif", 11)
                                .into_font()
                                .color(&RGBColor(90, 90, 90))
                                .pos(plotters::style::text_anchor::Pos::new(
                                    plotters::style::text_anchor::HPos::Center,
                                    plotters::style::text_anchor::VPos::Top,
                                )),
                        )))
                        .map_err(plot_err)?;
                    }
                }
                let mut draw = |bins: &[FaultBin],
                                rate: &dyn Fn(&FaultBin) -> crate::campaign::stats::Proportion,
                                col: RGBColor,
                                m: Marker,
                                slot: usize|
                 -> Result<()> {
                    for b in bins.iter().filter(|b| b.faults > 0) {
                        let p = rate(b);
                        // slots spread over the middle 70 % of the bin
                        let off = (slot as f64 + 0.5) / nseries as f64 - 0.5;
                        let x = if b.hi > b.lo {
                            0.5 * (b.lo + b.hi) + 0.7 * off * (b.hi - b.lo)
                        } else {
                            b.lo + 0.7 * off * span / 10.0
                        };
                        if p.ci_low.is_finite() && p.ci_high.is_finite() {
                            c.draw_series(std::iter::once(PathElement::new(
                                vec![(x, p.ci_low), (x, p.ci_high)],
                                col.mix(0.8).stroke_width(2),
                            )))
                            .map_err(plot_err)?;
                        }
                        if p.rate.is_finite() {
                            draw_marker(&mut c, (x, p.rate), m, 4, col)?;
                        }
                    }
                    Ok(())
                };
                for (k, (_, s)) in pols.iter().enumerate() {
                    draw(&bins_of(s), &|b| b.success, color(k), marker(k), k)?;
                    if !same_detection {
                        draw(
                            &bins_of(s),
                            &|b| b.detection,
                            color(k),
                            Marker::Ring,
                            np + k,
                        )?;
                    }
                }
                if same_detection {
                    draw(
                        &b0,
                        &|b| b.detection,
                        RGBColor(40, 40, 40),
                        Marker::Ring,
                        np,
                    )?;
                }
            }
        }
        let mut items: Vec<LegendItem> = pols
            .iter()
            .enumerate()
            .map(|(k, (p, _))| {
                LegendItem::new(
                    format!("success, {}", p.name()),
                    color(k),
                    Line::None,
                    marker(k),
                )
            })
            .collect();
        if same_detection {
            items.push(LegendItem::new(
                "detection (all policies)",
                RGBColor(40, 40, 40),
                Line::None,
                Marker::Ring,
            ));
        } else {
            items.extend(pols.iter().enumerate().map(|(k, (p, _))| {
                LegendItem::new(
                    format!("detection, {}", p.name()),
                    color(k),
                    Line::None,
                    Marker::Ring,
                )
            }));
        }
        legend_strip(&legend, &items)?;
        root.present().map_err(plot_err)?;
    }
    Ok(Some(svg))
}

fn fmt(x: f64) -> String {
    if x.is_finite() {
        format!("{x:.4}")
    } else {
        "–".into()
    }
}

/// The coverage table: one row per injected component, the structural
/// prediction beside the measured figures. A figure that is the same under
/// every policy (detection depends on the policy only after a first
/// reconfiguration) has one column; one that differs has a column per policy.
pub fn coverage_table(
    pols: &Pols,
    detectability: Option<&crate::campaign::detectability::Detectability>,
    fsm: &FaultSignatureMatrix,
) -> String {
    let comps: Vec<&str> = crate::faults::Component::ALL
        .iter()
        .map(|c| c.name())
        .filter(|c| {
            pols.iter()
                .any(|(_, s)| s.coverage.get(c).is_some_and(|d| d.injected > 0))
        })
        .collect();
    if comps.is_empty() {
        return "<p>No fault was injected.</p>\n".into();
    }
    type Cell = fn(&Detection) -> String;
    let metrics: [(&str, Cell); 5] = [
        ("injected", |d| d.injected.to_string()),
        ("detected", |d| d.detected.to_string()),
        ("rate [95 % CI]", |d| {
            format!("{} [{}, {}]", fmt(d.rate), fmt(d.ci_low), fmt(d.ci_high))
        }),
        ("mean delay [s]", |d| fmt(d.mean_delay_s)),
        ("p95 delay [s]", |d| fmt(d.p95_delay_s)),
    ];
    let cell = |s: &PolicySummary, c: &str, f: Cell| s.coverage.get(c).map(f).unwrap_or_default();
    // per metric: one column (every policy the same) or one per policy
    let columns: Vec<(String, Vec<Option<usize>>)> = metrics
        .iter()
        .map(|(name, f)| {
            let same = comps.iter().all(|c| {
                pols.iter()
                    .all(|(_, s)| cell(s, c, *f) == cell(&pols[0].1, c, *f))
            });
            if same {
                (name.to_string(), vec![None])
            } else {
                (name.to_string(), (0..pols.len()).map(Some).collect())
            }
        })
        .collect();
    let mut head = String::from("<tr><th>component</th><th>monitorable</th><th>isolable</th>");
    if detectability.is_some() {
        head += "<th>revealed here (peak / threshold)</th><th>fault-free twin</th>";
    }
    for ((name, _), (_, cols)) in metrics.iter().zip(&columns) {
        for c in cols {
            match c {
                None => head += &format!("<th>{}</th>", html_escape(name)),
                Some(k) => {
                    head += &format!(
                        "<th>{}<br>{}</th>",
                        html_escape(name),
                        html_escape(pols[*k].0.name())
                    )
                }
            }
        }
    }
    head += "</tr>\n";
    let mut rows = String::new();
    for c in &comps {
        let yes = |b: bool| if b { "yes" } else { "no" };
        let (m, i) = fsm
            .structure(c)
            .map(|(m, i)| (yes(m), yes(i)))
            .unwrap_or(("?", "?"));
        rows += &format!("<tr><td>{}</td><td>{m}</td><td>{i}</td>", html_escape(c));
        if let Some(d) = &detectability {
            let (here, twin) = d.get(c).map_or((String::new(), String::new()), |e| {
                (
                    crate::campaign::detectability::describe(e),
                    format!("{:.2e}", e.fault_free_ratio),
                )
            });
            rows += &format!(
                "<td class=\"num\">{}</td><td class=\"num\">{}</td>",
                html_escape(&here),
                html_escape(&twin)
            );
        }
        for ((_, f), (_, cols)) in metrics.iter().zip(&columns) {
            for k in cols {
                let s = &pols[k.unwrap_or(0)].1;
                rows += &format!("<td class=\"num\">{}</td>", html_escape(&cell(s, c, *f)));
            }
        }
        rows += "</tr>\n";
    }
    let note = if columns.iter().all(|(_, c)| c.len() == 1) {
        format!(
            "<p>The same under every policy ({}): one table.</p>\n",
            html_escape(
                &pols
                    .iter()
                    .map(|(p, _)| p.name())
                    .collect::<Vec<_>>()
                    .join(", ")
            )
        )
    } else {
        "<p>A column per policy where the policies' figures differ (detection depends on the policy only after a first reconfiguration); one column where they are the same.</p>\n".into()
    };
    format!("{note}<div class=\"wide\"><table>{head}{rows}</table></div>\n")
}

/// The report's sentence on the coverage table's "revealed here" column.
const EXCITATION_NOTE: &str = "<p>Monitorable says that a fault enters a residual; <em>revealed here</em> says whether it enters it enough on this campaign's own lead profile, horizon, thresholds and debounce: each component's fault, abrupt, at the end of the campaign's magnitude range with the larger |d|, in each sensor mode drawn, at the earliest and latest onset, on the first candidate wheel of the first candidate vehicle, simulated noise-free with policy none; the peak is the largest threshold scale at which the fault's own wheel is declared at or after the onset (above 1: detected); <em>yes</em> when it is above 1 at every simulated onset, <em>partly</em> at some, <em>no</em> at none. The figure describes the profile, not the detection rate: the campaign draws smaller magnitudes, other wheels, onsets and profiles, and noise. The fault-free twin's figure over the same samples is the discretisation alone. A component monitorable but not revealed (L_m, J_a at cruise: they enter only through L di/dt and J dw/dt) needs a manoeuvre, e.g. a step of the lead profile, or lower thresholds.</p>\n";

/// The runs that did not succeed under `pols` (`point`: the sweep point
/// they belong to), with the command that replays each (the first
/// [`crate::campaign::summary::FAILED_LISTED`] per policy): a line per
/// policy, its table folded in a `<details>` (open it to read the runs).
pub fn failed_runs_html(pols: &Pols, point: Option<usize>, dir: &std::path::Path) -> String {
    let total: u64 = pols.iter().map(|(_, s)| s.failed_runs).sum();
    if total == 0 {
        return "<p>Every run succeeded under every policy.</p>\n".into();
    }
    let mut out = String::new();
    for (p, s) in pols {
        if s.failed_runs == 0 {
            out += &format!("<p>{}: no failed run.</p>\n", html_escape(p.name()));
            continue;
        }
        let listed = s.failed_listed.len() as u64;
        out += &format!(
            "<details class=\"failed\"><summary>{}: {} of {} runs did not succeed{}</summary>\n<div class=\"wide\"><table><tr><th>run</th><th>outcome</th><th>why</th><th>progress</th><th>replay</th></tr>\n",
            html_escape(p.name()),
            s.failed_runs,
            s.runs,
            if listed < s.failed_runs {
                format!(" (the first {listed} listed)")
            } else {
                String::new()
            }
        );
        for f in &s.failed_listed {
            let why = match (f.outcome, f.collision, f.lane_departure) {
                ("diverged", _, _) => "diverged",
                (_, true, true) => "collision, lane departure",
                (_, true, false) => "collision",
                (_, false, true) => "lane departure",
                _ => "too little progress",
            };
            out += &format!(
                "<tr><td class=\"num\">{}</td><td>{}</td><td>{why}</td><td class=\"num\">{}</td><td><code>{}</code></td></tr>\n",
                f.run,
                f.outcome,
                fmt(f.progress_ratio),
                html_escape(&crate::campaign::replay::replay_command(dir, f.run, *p, point))
            );
        }
        out += "</table></div>\n";
        if listed < s.failed_runs {
            out += &format!(
                "<p>… and {} more (runs.csv has every row).</p>\n",
                s.failed_runs - listed
            );
        }
        out += "</details>\n";
    }
    out
}

/// The report's line on the fault-free twins of `pols`' runs.
fn twins_html(pols: &Pols) -> String {
    let t = pols.first().map(|(_, s)| s.twins).unwrap_or_default();
    format!(
        "<p>Fault-free twins: {} runs, {} nominal, {} failed (lane departure {}, collision {}, progress {}), {} diverged: {} % failing (a warning above {} %).</p>\n",
        t.runs,
        t.nominal,
        t.failed,
        t.lane_departure,
        t.collision,
        t.progress,
        t.diverged,
        fmt(100.0 * t.failed_share),
        fmt(100.0 * t.warn_above),
    )
}

/// A McNemar p-value as the report prints it: `p = 0.0123`, or
/// `p < 0.0001` below what four decimals show.
pub fn p_text(p: f64) -> String {
    if !p.is_finite() {
        "p –".into()
    } else if p < 0.0001 {
        "p < 0.0001".into()
    } else {
        format!("p = {p:.4}")
    }
}

/// A paired difference as the report prints it: `difference [low, high],
/// p = …`, or, where the two policies agree on every paired run (neither
/// has a run the other has not), that they are identical on every run.
pub fn paired_text(pp: &crate::campaign::stats::Paired) -> String {
    if pp.n > 0 && pp.a_only == 0 && pp.b_only == 0 {
        format!("identical on every run ({} paired)", pp.n)
    } else {
        format!(
            "{} [{}, {}], {}",
            fmt(pp.difference),
            fmt(pp.ci_low),
            fmt(pp.ci_high),
            p_text(pp.mcnemar_p)
        )
    }
}

/// The ranking of `pols` by estimated success, best first (policies of
/// equal estimates share a rank), each with its Wilson interval, its
/// paired difference against paper and, against the next-ranked policy,
/// the paired difference of their attributable failure rates.
pub fn ranking_table(pols: &Pols) -> String {
    let mut order: Vec<usize> = (0..pols.len()).collect();
    let rate = |k: usize| {
        let r = pols[k].1.success.rate;
        if r.is_finite() {
            r
        } else {
            f64::NEG_INFINITY
        }
    };
    order.sort_by(|&a, &b| rate(b).total_cmp(&rate(a)));
    let mut rows = String::new();
    let mut rank = 0;
    for (i, &k) in order.iter().enumerate() {
        if i == 0 || rate(k) != rate(order[i - 1]) {
            rank = i + 1;
        }
        let (p, s) = &pols[k];
        let paper = s
            .paired_vs_paper
            .as_ref()
            .map(paired_text)
            .unwrap_or_else(|| "–".into());
        let next = order.get(i + 1).map(|&n| pols[n].0.name());
        let vs_next = next
            .and_then(|n| s.attributable_vs.get(n).map(|pp| (n, pp)))
            .map(|(n, pp)| format!("− {}: {}", html_escape(n), paired_text(pp)))
            .unwrap_or_else(|| "–".into());
        rows += &format!(
            "<tr><td class=\"num\">{rank}</td><td>{}</td><td class=\"num\">{} [{}, {}]</td><td class=\"num\">{paper}</td><td class=\"num\">{} [{}, {}]</td><td class=\"num\">{vs_next}</td></tr>\n",
            html_escape(p.name()),
            fmt(s.success.rate),
            fmt(s.success.ci_low),
            fmt(s.success.ci_high),
            fmt(s.attributable_failure.rate),
            fmt(s.attributable_failure.ci_low),
            fmt(s.attributable_failure.ci_high),
        );
    }
    format!(
        "<p>Best first by estimated success; where two intervals overlap the order between them is not established by these runs (the paired columns say more: they compare the same draws).</p>\n<div class=\"wide\"><table class=\"ranking\"><tr><th>rank</th><th>policy</th><th>success [95 % CI]</th><th>success − paper [95 % CI], McNemar</th><th>attributable failure [95 % CI]</th><th>attributable failure − next-ranked [95 % CI], McNemar</th></tr>\n{rows}</table></div>\n"
    )
}

/// A figure of the report: the file it is written to (a plain campaign's,
/// or a sweep's point 0), its caption and its SVG.
pub struct Figure {
    pub file: &'static str,
    pub caption: String,
    pub svg: String,
}

/// The figures of `pols` (`label`: appended to each title, `", point 3"`
/// for a sweep's point 3, empty for a plain campaign).
pub fn figures(pols: &Pols, dt: f64, label: &str) -> Result<Vec<Figure>> {
    let mut out = vec![
        Figure {
            file: "success.svg",
            caption: "Success per policy".into(),
            svg: success_svg(pols, label)?,
        },
        Figure {
            file: "progress.svg",
            caption: "Progress ratio".into(),
            svg: progress_svg(pols, label)?,
        },
        Figure {
            file: "margins.svg",
            caption: "Severity margins: how close the runs came to a collision and to leaving \
                      the lane (at or below 0: that failure)"
                .into(),
            svg: margins_svg(pols, label)?,
        },
        Figure {
            file: "spacing.svg",
            caption: "String stability: each vehicle's peak spacing error, from [mission] \
                      string_from_s on (growing down the platoon: not string stable)"
                .into(),
            svg: spacing_svg(pols, label)?,
        },
        Figure {
            file: "delays.svg",
            caption: "Detection delay (log axis; a delay below one step is drawn at one step)"
                .into(),
            svg: delays_svg(pols, dt, label)?,
        },
    ];
    if let Some(svg) = paired_svg(pols, label)? {
        out.push(Figure {
            file: "paired.svg",
            caption: "Paired difference against paper".into(),
            svg,
        });
    }
    if let Some(svg) = fault_params_svg(pols, label)? {
        out.push(Figure {
            file: "faults.svg",
            caption:
                "Success and detection against fault magnitude and onset (95 % Wilson intervals)"
                    .into(),
            svg,
        });
    }
    Ok(out)
}

/// The sections of one result (a plain campaign's, or a sweep point's):
/// policies, ranking, failures caused by the faults, coverage, figures,
/// the threshold ROC (`roc`) and the failed runs. `h`: the heading level
/// (`2` in a plain report, `3` inside a sweep point's section); `id`: the
/// prefix of the headings' ids; `of`: the text that names the point in
/// every caption (empty for a plain campaign). Returns the HTML and the
/// table of contents' entries `(id, title)`.
#[allow(clippy::too_many_arguments)]
fn result_sections(
    pols: &Pols,
    detectability: Option<&crate::campaign::detectability::Detectability>,
    fsm: &FaultSignatureMatrix,
    figures: &[Figure],
    roc: Option<&str>,
    point: Option<usize>,
    h: u8,
    id: &str,
    of: &str,
    dir: &std::path::Path,
) -> (String, Vec<(String, String)>) {
    let mut toc = Vec::new();
    let mut out = String::new();
    let mut heading = |out: &mut String, key: &str, title: &str| {
        let hid = format!("{id}{key}");
        *out += &format!("<span id=\"{hid}\"></span><h{h}>{title}{of}</h{h}>\n");
        toc.push((hid, title.to_string()));
    };
    let mut policy_rows = String::new();
    for (p, s) in pols {
        let paired = s
            .paired_vs_paper
            .as_ref()
            .map(paired_text)
            .unwrap_or_else(|| "–".into());
        policy_rows += &format!(
            "<tr><td>{}</td><td class=\"num\">{}</td><td class=\"num\">{} [{}, {}]</td><td class=\"num\">{}</td><td class=\"num\">{}</td><td class=\"num\">{}</td><td class=\"num\">{}</td><td class=\"num\">{}</td><td class=\"num\">{}</td><td class=\"num\">{}</td><td class=\"num\">{paired}</td></tr>\n",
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
    heading(&mut out, "policies", "Policies");
    out += &format!("<div class=\"wide\"><table><tr><th>policy</th><th>runs</th><th>success [95 % CI]</th><th>nominal</th><th>degraded</th><th>failed</th><th>diverged</th><th>mean progress</th><th>detection rate</th><th>false-alarm runs</th><th>success − paper [95 % CI], McNemar</th></tr>\n{policy_rows}</table></div>\n");
    heading(&mut out, "ranking", "Ranking");
    out += &ranking_table(pols);
    let mut attributable_rows = String::new();
    for (p, s) in pols {
        let af = &s.attributable_failure;
        let vs: String = pols
            .iter()
            .map(|(o, _)| match s.attributable_vs.get(o.name()) {
                Some(pp) => format!("<td class=\"num\">{}</td>", paired_text(pp)),
                None => "<td class=\"num\">–</td>".to_string(),
            })
            .collect();
        attributable_rows += &format!(
            "<tr><td>{}</td><td class=\"num\">{} / {}</td><td class=\"num\">{} [{}, {}]</td><td class=\"num\">{}</td>{vs}</tr>\n",
            html_escape(p.name()),
            af.k,
            af.n,
            fmt(af.rate),
            fmt(af.ci_low),
            fmt(af.ci_high),
            s.failed_with_twin,
        );
    }
    let attributable_head: String = pols
        .iter()
        .map(|(o, _)| format!("<th>− {} [95 % CI], McNemar</th>", html_escape(o.name())))
        .collect();
    heading(&mut out, "attributable", "Failures caused by the faults");
    out += &twins_html(pols);
    out += &format!("<p>A failure is the faults' when the run's fault-free, noise-free, policy-free twin (same draws) does not fail. Rate: failed runs among the runs (not diverged) whose twin is nominal; differences: the row's policy minus the column's, on the runs whose twin is nominal and neither diverged.</p>\n<div class=\"wide\"><table><tr><th>policy</th><th>failed / twin nominal</th><th>attributable failure [95 % CI]</th><th>failed with their twin</th>{attributable_head}</tr>\n{attributable_rows}</table></div>\n");
    heading(&mut out, "coverage", "Fault coverage per component");
    out += "<p>Structural prediction (monitorable, isolable) from the paper's fault signature matrix beside the measured detection.</p>\n";
    if detectability.is_some() {
        out += EXCITATION_NOTE;
    }
    out += &coverage_table(pols, detectability, fsm);
    heading(&mut out, "figures", "Figures");
    for f in figures {
        out += &format!(
            "<figure><figcaption>{}{of}</figcaption>{}</figure>\n",
            html_escape(&f.caption),
            f.svg
        );
    }
    if let Some(roc) = roc {
        heading(&mut out, "roc", "Threshold ROC");
        out += roc;
    }
    heading(&mut out, "failed", "Failed runs");
    out += "<p>Each command re-creates the run and records it in full (timeseries.csv, summary.json, plots).</p>\n";
    out += &failed_runs_html(pols, point, dir);
    (out, toc)
}

/// A self-contained HTML report (inline SVG, no external assets); `fsm` is
/// the structural prediction set beside the measured detection;
/// `figures`: per point (one for a plain campaign) its figures; `roc`: the
/// threshold ROC's section body.
pub fn report_html(
    spec: &CampaignSpec,
    r: &CampaignResult,
    fsm: &FaultSignatureMatrix,
    figures: &[Vec<Figure>],
    sweep_svg: Option<&str>,
    roc: Option<&str>,
    dir: &std::path::Path,
) -> String {
    // (id, title, the sections under it)
    type Entry = (String, String, Vec<(String, String)>);
    let mut toc: Vec<Entry> = Vec::new();
    let mut body = String::new();
    match &spec.sweep {
        None => {
            let (html, entries) = result_sections(
                &r.policies,
                r.detectability.as_ref(),
                fsm,
                figures.first().map_or(&[][..], |f| f.as_slice()),
                roc,
                None,
                2,
                "",
                "",
                dir,
            );
            body += &html;
            for (id, title) in entries {
                toc.push((id, title, Vec::new()));
            }
        }
        Some(sw) => {
            body += &format!(
                "<span id=\"sweep\"></span><h2>Sweep</h2>\n{}{}",
                super::sweep::points_html(sw, r),
                sweep_svg
                    .map(|svg| format!(
                        "<figure><figcaption>{}</figcaption>{svg}</figure>\n",
                        super::sweep::caption(sw)
                    ))
                    .unwrap_or_default()
            );
            toc.push(("sweep".into(), "Sweep".into(), Vec::new()));
            body += "<p>Each point's sections follow, folded: open a point to read its tables and figures (every caption names its point).</p>\n";
            for (k, pol) in r.points.iter().enumerate() {
                let values = html_escape(&sw.describe(k));
                let of = format!(", point {k}");
                let (html, entries) = result_sections(
                    pol,
                    r.points_detectability.get(k).and_then(|d| d.as_ref()),
                    fsm,
                    figures.get(k).map_or(&[][..], |f| f.as_slice()),
                    None,
                    Some(k),
                    3,
                    &format!("p{k}-"),
                    &of,
                    dir,
                );
                let headline: String = pol
                    .iter()
                    .map(|(p, s)| format!("{} {}", html_escape(p.name()), fmt(s.success.rate)))
                    .collect::<Vec<_>>()
                    .join(", ");
                body += &format!(
                    "<details class=\"point\" id=\"point-{k}\" data-point=\"{k}\"><summary><h2>Point {k}: {values}</h2> <span class=\"headline\">success: {headline}</span></summary>\n{html}</details>\n"
                );
                toc.push((
                    format!("point-{k}"),
                    format!("Point {k}: {values}"),
                    entries,
                ));
            }
        }
    }
    let mut nav = String::from("<nav class=\"toc\"><h2>Contents</h2><ol>\n");
    for (id, title, sub) in &toc {
        nav += &format!("<li><a href=\"#{id}\">{title}</a>");
        if !sub.is_empty() {
            nav += " <span class=\"sub\">(";
            nav += &sub
                .iter()
                .map(|(id, t)| format!("<a href=\"#{id}\">{}</a>", t.to_lowercase()))
                .collect::<Vec<_>>()
                .join(", ");
            nav += ")</span>";
        }
        nav += "</li>\n";
    }
    nav += "</ol></nav>\n";
    let warnings: String = r
        .warnings(spec)
        .iter()
        .map(|w| {
            format!(
                "<div class=\"warning\" role=\"alert\"><strong>Warning:</strong> {}</div>\n",
                html_escape(w)
            )
        })
        .collect();
    format!(
        r#"<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>platoon campaign: {name}</title>
<style>body{{font-family:sans-serif;margin:2em 16px;color:#222}}p,h1,nav,div.warning{{max-width:75em}}table{{border-collapse:collapse;margin:1em 0;font-size:14px}}td,th{{border:1px solid #ccc;padding:3px 6px;text-align:right}}td:first-child,th:first-child{{text-align:left}}td.num,td code{{white-space:nowrap}}div.wide{{overflow-x:auto;max-width:100%}}figure{{margin:1.5em 0}}figcaption{{font-weight:bold}}svg{{max-width:100%;height:auto}}p code{{overflow-wrap:anywhere}}div.warning{{border:2px solid #c60;background:#fff3e0;padding:8px 12px;margin:1em 0}}details.point{{border-top:1px solid #ccc;padding:4px 0}}details.point>summary{{cursor:pointer}}details.point>summary h2{{display:inline;font-size:1.25em}}span.headline{{color:#555;margin-left:1em}}details.failed{{margin:0.5em 0}}nav.toc ol{{margin:0.3em 0}}nav.toc span.sub{{color:#555;font-size:90%}}</style>
</head><body>
<h1>Campaign {name}</h1>
<p>{description}</p>
{warnings}<p>runs {lo}..{hi} of {total}, seed {seed}, horizon {horizon} s, dt {dt} s; backend {kind} ({adapter}); {secs:.1} s; campaign sha256 <code>{sha}</code></p>
{nav}{body}</body></html>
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
/// measured detection; see [`crate::bondgraph::wheel_fsm`]). A sweep's
/// `success.svg`, `progress.svg`, `delays.svg`, `paired.svg` and
/// `faults.svg` are its point 0's (their titles say so); report.html has
/// every point's.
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
        &serde_json::to_vec_pretty(&summary).map_err(|e| Error::json("summary.json", e))?,
    )?;
    out.write("summary.csv", &summary_csv(r)?)?;
    if let Some(sw) = &spec.sweep {
        out.write("points.csv", &points_csv(sw)?)?;
    }
    let per_point: Vec<Vec<Figure>> = if spec.sweep.is_some() && !r.points.is_empty() {
        r.points
            .iter()
            .enumerate()
            .map(|(k, pol)| figures(pol, spec.dt, &format!(", point {k}")))
            .collect::<Result<_>>()?
    } else {
        vec![figures(&r.policies, spec.dt, "")?]
    };
    for f in per_point.first().into_iter().flatten() {
        out.write(f.file, f.svg.as_bytes())?;
    }
    let sweep = super::sweep::sweep_svg(spec.sweep.as_ref(), r)?;
    if let Some(svg) = &sweep {
        out.write("sweep.svg", svg.as_bytes())?;
    }
    let roc = match &r.roc {
        Some(roc) => {
            out.write("roc.csv", &super::roc::roc_csv(roc)?)?;
            let svg = super::roc::roc_svg(roc)?;
            out.write("roc.svg", svg.as_bytes())?;
            Some(super::roc::roc_section(roc, &svg))
        }
        None => None,
    };
    let html = report_html(
        spec,
        r,
        fsm,
        &per_point,
        sweep.as_deref(),
        roc.as_deref(),
        out.final_dir(),
    );
    out.write("report.html", html.as_bytes())?;
    write_manifest(spec, r, shard, out)?;
    Ok(summary)
}

/// Writes `manifest.json`, last: the campaign's identity (campaign file
/// SHA-256, seed, run count, shard, run range) and the SHA-256 and size of
/// every other file in the folder ([`crate::store::manifest`]), so that
/// `campaign merge` can refuse a shard whose files changed after they were
/// written.
pub fn write_manifest(
    spec: &CampaignSpec,
    r: &CampaignResult,
    shard: (u64, u64),
    out: &OutputDir,
) -> Result<()> {
    manifest::write(
        out,
        json!({
            "campaign": spec.name,
            "campaign_sha256": spec.sha256,
            "seed": spec.seed,
            "campaign_runs": spec.runs,
            "shard": {"k": shard.0, "n": shard.1},
            "run_range": [r.runs.start, r.runs.end],
        }),
    )
}

#[cfg(test)]
mod tests {
    use super::{p_text, paired_text};
    use crate::campaign::stats::Paired;

    fn paired(a_only: u64, b_only: u64, p: f64) -> Paired {
        Paired {
            n: 10,
            a_only,
            b_only,
            difference: (a_only as f64 - b_only as f64) / 10.0,
            ci_low: -0.1,
            ci_high: 0.3,
            mcnemar_p: p,
        }
    }

    #[test]
    fn p_values_below_four_decimals_read_as_a_bound() {
        assert_eq!(p_text(0.0), "p < 0.0001");
        assert_eq!(p_text(3e-7), "p < 0.0001");
        assert_eq!(p_text(0.0001), "p = 0.0001");
        assert_eq!(p_text(0.0314159), "p = 0.0314");
        assert_eq!(p_text(f64::NAN), "p –");
    }

    #[test]
    fn policies_that_agree_on_every_run_are_called_identical() {
        assert_eq!(
            paired_text(&paired(0, 0, 1.0)),
            "identical on every run (10 paired)"
        );
        assert_eq!(
            paired_text(&paired(2, 0, 0.5)),
            "0.2000 [-0.1000, 0.3000], p = 0.5000"
        );
        // a difference of 0 from runs that disagree both ways is not identity
        assert!(paired_text(&paired(1, 1, 1.0)).starts_with("0.0000 ["));
    }
}
