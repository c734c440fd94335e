//! The threshold ROC's outputs (`[fdi] roc`): `roc.csv`, `roc.svg` and the
//! report's "Threshold ROC" section, from [`crate::campaign::roc::Roc`].

use super::html_escape;
use crate::campaign::roc::{Roc, ROC_COLUMNS};
use crate::campaign::rows::csv_bytes;
use crate::{Error, Result};
use plotters::prelude::*;

fn plot_err(e: impl std::fmt::Display) -> Error {
    Error::plot("roc.svg", e)
}

/// `roc.csv` (columns: [`ROC_COLUMNS`]).
pub fn roc_csv(roc: &Roc) -> Result<Vec<u8>> {
    csv_bytes(ROC_COLUMNS, roc.records().into_iter())
}

/// Detection rate against false-alarm rate per policy (the curve over the
/// levels, the acting thresholds' point ringed), and the mean detection
/// delay against the threshold scale (log axis).
pub fn roc_svg(roc: &Roc) -> Result<String> {
    use super::plots::{color, legend_strip, LegendItem, LEGEND_WIDTH};
    let (width, height) = (1100u32, 430u32);
    let scales: Vec<f64> = roc
        .policies
        .first()
        .map(|p| p.levels.iter().map(|l| l.scale).collect())
        .unwrap_or_default();
    let (s_lo, s_hi) = (
        scales.first().copied().unwrap_or(0.1) / 1.2,
        scales.last().copied().unwrap_or(10.0) * 1.2,
    );
    let mut d_max: f64 = 0.0;
    for p in &roc.policies {
        for l in &p.levels {
            if l.detection.mean_delay_s.is_finite() {
                d_max = d_max.max(l.detection.mean_delay_s);
            }
        }
    }
    let d_max = if d_max > 0.0 { d_max * 1.1 } else { 1.0 };
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (width, height)).into_drawing_area();
        root.fill(&WHITE).map_err(plot_err)?;
        let (plots, legend) = root.split_horizontally(width - LEGEND_WIDTH);
        let (left, right) = plots.split_horizontally((width - LEGEND_WIDTH) / 2);
        let mut a = ChartBuilder::on(&left)
            .caption("Detection against false alarms", ("sans-serif", 17))
            .margin(14)
            .x_label_area_size(40)
            .y_label_area_size(55)
            .build_cartesian_2d(0f64..1.02, 0f64..1.02)
            .map_err(plot_err)?;
        a.configure_mesh()
            .x_desc("false-alarm rate (runs)")
            .y_desc("detection rate (faults)")
            .draw()
            .map_err(plot_err)?;
        let mut b = ChartBuilder::on(&right)
            .caption("Mean detection delay against threshold", ("sans-serif", 17))
            .margin(14)
            .x_label_area_size(40)
            .y_label_area_size(55)
            .build_cartesian_2d((s_lo..s_hi).log_scale(), 0f64..d_max)
            .map_err(plot_err)?;
        b.configure_mesh()
            .x_desc("threshold scale (log)")
            .y_desc("mean delay [s]")
            .draw()
            .map_err(plot_err)?;
        for (k, p) in roc.policies.iter().enumerate() {
            let col = color(k);
            let pts: Vec<(f64, f64)> = p
                .levels
                .iter()
                .filter(|l| l.false_alarm.rate.is_finite() && l.detection.rate.is_finite())
                .map(|l| (l.false_alarm.rate, l.detection.rate))
                .collect();
            a.draw_series(LineSeries::new(pts.clone(), col.stroke_width(2)))
                .map_err(plot_err)?;
            a.draw_series(pts.iter().map(|&xy| Circle::new(xy, 3, col.filled())))
                .map_err(plot_err)?;
            if let Some(u) = p.levels.get(roc.unit_level) {
                if u.false_alarm.rate.is_finite() && u.detection.rate.is_finite() {
                    a.draw_series(std::iter::once(Circle::new(
                        (u.false_alarm.rate, u.detection.rate),
                        8,
                        col.stroke_width(2),
                    )))
                    .map_err(plot_err)?;
                }
            }
            let delays: Vec<(f64, f64)> = p
                .levels
                .iter()
                .filter(|l| l.detection.mean_delay_s.is_finite())
                .map(|l| (l.scale, l.detection.mean_delay_s))
                .collect();
            b.draw_series(LineSeries::new(delays.clone(), col.stroke_width(2)))
                .map_err(plot_err)?;
            b.draw_series(delays.iter().map(|&xy| Circle::new(xy, 3, col.filled())))
                .map_err(plot_err)?;
        }
        let mut items: Vec<LegendItem> = roc
            .policies
            .iter()
            .enumerate()
            .map(|(k, p)| LegendItem {
                name: p.policy.to_string(),
                color: color(k),
                line: Some(true),
            })
            .collect();
        items.push(LegendItem {
            name: "ringed: scale 1".into(),
            color: RGBColor(60, 60, 60),
            line: None,
        });
        legend_strip(&legend, &items)?;
        root.present().map_err(plot_err)?;
    }
    Ok(svg)
}

fn fmt(x: f64) -> String {
    if x.is_finite() {
        format!("{x:.3}")
    } else {
        "–".into()
    }
}

/// The report's "Threshold ROC" section: the figure and, per policy, a
/// table of the levels (all components).
pub fn roc_section(roc: &Roc, svg: &str) -> String {
    let mut out = String::from("<h2>Threshold ROC</h2>\n");
    out += &format!(
        "<p>Shadow diagnosers at {} threshold scales (both thresholds times the scale, the acting debounce, on the same residuals; they never act). The level at scale 1 is the acting diagnoser. Every figure per component: roc.csv.</p>\n",
        roc.policies.first().map_or(0, |p| p.levels.len())
    );
    out += &format!("<figure><figcaption>Threshold ROC</figcaption>{svg}</figure>\n");
    for p in &roc.policies {
        out += &format!(
            "<h3>{}</h3>\n<div class=\"wide\"><table><tr><th>level</th><th>scale</th><th>r1</th><th>r2</th><th>detection [95 % CI]</th><th>false alarms [95 % CI]</th><th>mean delay [s]</th><th>p95 delay [s]</th></tr>\n",
            html_escape(p.policy)
        );
        for l in &p.levels {
            let unit = if l.level == roc.unit_level {
                " (acting)"
            } else {
                ""
            };
            out += &format!(
                "<tr><td>{}{unit}</td><td class=\"num\">{}</td><td class=\"num\">{}</td><td class=\"num\">{}</td><td class=\"num\">{} [{}, {}]</td><td class=\"num\">{} [{}, {}]</td><td class=\"num\">{}</td><td class=\"num\">{}</td></tr>\n",
                l.level,
                fmt(l.scale),
                fmt(l.r1_threshold),
                fmt(l.r2_threshold),
                fmt(l.detection.rate),
                fmt(l.detection.ci_low),
                fmt(l.detection.ci_high),
                fmt(l.false_alarm.rate),
                fmt(l.false_alarm.ci_low),
                fmt(l.false_alarm.ci_high),
                fmt(l.detection.mean_delay_s),
                fmt(l.detection.p95_delay_s),
            );
        }
        out += "</table></div>\n";
    }
    out
}
