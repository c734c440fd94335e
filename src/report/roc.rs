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

/// The lower end of roc.svg's log false-alarm axis: half of one run in
/// the largest count of valid runs (a rate of 0 is drawn there).
pub fn false_alarm_floor(roc: &Roc) -> f64 {
    let n = roc
        .policies
        .iter()
        .flat_map(|p| p.levels.iter().map(|l| l.false_alarm.n))
        .max()
        .unwrap_or(0)
        .max(1);
    0.5 / n as f64
}

/// Detection rate against false-alarm rate per policy (the curve over the
/// levels, each level's 95 % Wilson intervals on both rates, the acting
/// thresholds' level ringed), the false-alarm rate on a log axis (a rate
/// of 0 drawn at [`false_alarm_floor`]); and the mean detection delay
/// against the threshold scale (log axis). Each policy has its own line
/// style, width and marker, so that coinciding curves stay visible.
pub fn roc_svg(roc: &Roc) -> Result<String> {
    use super::plots::{
        color, draw_line, draw_marker, legend_strip, line, marker, LegendItem, Line, Marker,
        LEGEND_WIDTH,
    };
    let (width, height) = (1100u32, 450u32);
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
    let floor = false_alarm_floor(roc);
    let fa = |x: f64| x.max(floor);
    let np = roc.policies.len();
    let width_of = |k: usize| (5 - 2 * k as i32).max(2) as u32;
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (width, height)).into_drawing_area();
        root.fill(&WHITE).map_err(plot_err)?;
        let (plots, legend) = root.split_horizontally(width - LEGEND_WIDTH);
        let (left, right) = plots.split_horizontally((width - LEGEND_WIDTH) / 2);
        let mut a = ChartBuilder::on(&left)
            .caption("Detection against false alarms", ("sans-serif", 17))
            .margin(14)
            .x_label_area_size(56)
            .y_label_area_size(55)
            .build_cartesian_2d((floor / 1.5..1.5).log_scale(), 0f64..1.02)
            .map_err(plot_err)?;
        let x_desc = format!(
            "false-alarm rate (runs; log, 0 drawn at {})",
            super::plots::tick(floor, floor)
        );
        a.configure_mesh()
            .x_desc(x_desc.as_str())
            .y_desc("detection rate (faults)")
            .x_label_formatter(&|x| super::plots::tick(*x, *x))
            .y_label_formatter(&|y| super::plots::tick(*y, 1.0))
            .light_line_style(WHITE.mix(0.0))
            .draw()
            .map_err(plot_err)?;
        let mut b = ChartBuilder::on(&right)
            .caption("Mean detection delay against threshold", ("sans-serif", 17))
            .margin(14)
            .x_label_area_size(56)
            .y_label_area_size(55)
            .build_cartesian_2d((s_lo..s_hi).log_scale(), 0f64..d_max)
            .map_err(plot_err)?;
        b.configure_mesh()
            .x_desc("threshold scale (log; 1: the acting thresholds)")
            .y_desc("mean delay [s]")
            .x_label_formatter(&|x| super::plots::tick(*x, *x))
            .y_label_formatter(&|y| super::plots::tick(*y, d_max))
            .light_line_style(WHITE.mix(0.0))
            .draw()
            .map_err(plot_err)?;
        for (k, p) in roc.policies.iter().enumerate() {
            let col = color(k);
            let levels: Vec<_> = p
                .levels
                .iter()
                .filter(|l| l.false_alarm.rate.is_finite() && l.detection.rate.is_finite())
                .collect();
            for l in &levels {
                let (x, y) = (fa(l.false_alarm.rate), l.detection.rate);
                let (d, f) = (&l.detection, &l.false_alarm);
                if d.ci_low.is_finite() && d.ci_high.is_finite() {
                    a.draw_series(std::iter::once(PathElement::new(
                        vec![(x, d.ci_low), (x, d.ci_high)],
                        col.mix(0.35).stroke_width(1),
                    )))
                    .map_err(plot_err)?;
                }
                if f.ci_low.is_finite() && f.ci_high.is_finite() {
                    a.draw_series(std::iter::once(PathElement::new(
                        vec![(fa(f.ci_low), y), (fa(f.ci_high), y)],
                        col.mix(0.35).stroke_width(1),
                    )))
                    .map_err(plot_err)?;
                }
            }
            let pts: Vec<(f64, f64)> = levels
                .iter()
                .map(|l| (fa(l.false_alarm.rate), l.detection.rate))
                .collect();
            draw_line(&mut a, pts.clone(), line(k), col.stroke_width(width_of(k)))?;
            for &xy in &pts {
                draw_marker(&mut a, xy, marker(k), 4, col)?;
            }
            if let Some(u) = p.levels.get(roc.unit_level) {
                if u.false_alarm.rate.is_finite() && u.detection.rate.is_finite() {
                    draw_marker(
                        &mut a,
                        (fa(u.false_alarm.rate), u.detection.rate),
                        Marker::Ring,
                        9 + 2 * (np - 1 - k) as i32,
                        col,
                    )?;
                }
            }
            let delays: Vec<(f64, f64)> = p
                .levels
                .iter()
                .filter(|l| l.detection.mean_delay_s.is_finite())
                .map(|l| (l.scale, l.detection.mean_delay_s))
                .collect();
            draw_line(
                &mut b,
                delays.clone(),
                line(k),
                col.stroke_width(width_of(k)),
            )?;
            for &xy in &delays {
                draw_marker(&mut b, xy, marker(k), 4, col)?;
            }
        }
        let mut items: Vec<LegendItem> = roc
            .policies
            .iter()
            .enumerate()
            .map(|(k, p)| LegendItem::new(p.policy, color(k), line(k), marker(k)))
            .collect();
        items.push(LegendItem::new(
            "ringed: scale 1",
            RGBColor(60, 60, 60),
            Line::None,
            Marker::Ring,
        ));
        items.push(LegendItem::new(
            "bars: 95 % CI",
            RGBColor(150, 150, 150),
            Line::Solid,
            Marker::None,
        ));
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

/// The body of the report's "Threshold ROC" section (its heading is the
/// report's): the figure and, per policy, a table of the levels (all
/// components).
pub fn roc_section(roc: &Roc, svg: &str) -> String {
    let mut out = format!(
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
