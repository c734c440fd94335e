//! The report of a sweep: `sweep.svg` and the points table of report.html.
//!
//! One swept key (or `mode = "zip"`, drawn against its first key): four
//! panels, success, detection rate, false-alarm rate and mean progress
//! ratio against the swept value with 95 % intervals (Wilson for the rates,
//! normal for the mean), a line per policy. A grid of two keys: a heat map
//! of the success rate per policy, the value printed in each cell. A grid of
//! three or more keys: the four panels against the point index (points.csv
//! gives each point's values).

use super::html_escape;
use super::plots::{color, draw_marker, legend_strip, marker, LegendItem, Line, LEGEND_WIDTH};
use crate::campaign::spec::CampaignSweep as Sweep;
use crate::campaign::summary::PolicySummary;
use crate::campaign::sweep::SweepMode;
use crate::campaign::CampaignResult;
use crate::reconfig::{Policy, ReconfigurationPolicy};
use crate::{Error, Result};
use plotters::prelude::*;

fn plot_err(e: impl std::fmt::Display) -> Error {
    Error::plot("sweep.svg", e)
}

/// The four figures of one policy at one point: `(low, estimate, high)`.
fn figures(s: &PolicySummary) -> [(f64, f64, f64); 4] {
    let p = |x: &crate::campaign::stats::Proportion| (x.ci_low, x.rate, x.ci_high);
    let d = &s.detection;
    [
        p(&s.success),
        (d.ci_low, d.rate, d.ci_high),
        p(&s.false_alarm),
        s.progress_mean_ci(),
    ]
}

/// The unit of sweep key `name` as an axis shows it (`None`: none known).
pub fn key_unit(name: &str) -> Option<String> {
    let u = match name {
        "fdi.r1" => "V",
        "fdi.r2" => "N m",
        "fdi.debounce" => "samples",
        "noise.current_std_a" => "A",
        "noise.speed_std_rad_s" => "rad/s",
        "faults.per_platoon" => "faults",
        "faults.intermittent_duty" => "fraction of the period",
        "mission.min_progress" | "mission.nominal_progress" => "progress ratio",
        "control.max_steer" => "rad",
        n if n.starts_with("spread.") => "relative std",
        n if n.starts_with("faults.components.") => "relative weight",
        n if n.starts_with("faults.magnitude.") => "d",
        n if n.ends_with("_s") => "s",
        n => {
            return crate::fmu::MODEL_PARAMS
                .iter()
                .find(|p| p.name == n)
                .map(|p| p.unit.to_string())
        }
    };
    Some(u.to_string())
}

/// `name [unit]`, or `name` where no unit is known.
pub fn key_label(name: &str) -> String {
    match key_unit(name) {
        Some(u) => format!("{name} [{u}]"),
        None => name.to_string(),
    }
}

/// What `sweep.svg` draws, for its caption.
pub fn caption(sw: &Sweep) -> &'static str {
    if sw.mode == SweepMode::Grid && sw.keys.len() == 2 {
        "Success rate per policy over the grid (the value in each cell; the colour bar gives the scale)"
    } else if sw.mode == SweepMode::Grid && sw.keys.len() > 2 {
        "Success, detection, false alarms and mean progress against the point index (95 % intervals; points.csv gives the values)"
    } else {
        "Success, detection, false alarms and mean progress against the swept value (95 % intervals)"
    }
}

/// `sweep.svg`, or `None` for a plain campaign.
pub fn sweep_svg(sweep: Option<&Sweep>, r: &CampaignResult) -> Result<Option<String>> {
    let Some(sw) = sweep else { return Ok(None) };
    if r.points.is_empty() {
        return Ok(None);
    }
    if sw.mode == SweepMode::Grid && sw.keys.len() == 2 {
        return heat_map(sw, r).map(Some);
    }
    lines(sw, r).map(Some)
}

fn lines(sw: &Sweep, r: &CampaignResult) -> Result<String> {
    let by_index = sw.mode == SweepMode::Grid && sw.keys.len() > 2;
    let xs: Vec<f64> = (0..sw.points.len())
        .map(|p| if by_index { p as f64 } else { sw.x(p, 0) })
        .collect();
    let key = &sw.keys[0];
    let x_desc = if by_index {
        "point (points.csv)".to_string()
    } else if key.kind.is_pair() {
        format!("{} (midpoint of [lo, hi])", key_label(&key.name))
    } else {
        key_label(&key.name)
    };
    let (mut x0, mut x1) = xs
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &x| {
            (a.min(x), b.max(x))
        });
    let span = (x1 - x0).abs();
    let pad = if span > 0.0 {
        0.06 * span
    } else {
        0.5 + 0.05 * x0.abs()
    };
    x0 -= pad;
    x1 += pad;
    let policies: Vec<Policy> = r.points[0].iter().map(|(p, _)| *p).collect();
    let np = policies.len();
    // the order of the points along x
    let mut order: Vec<usize> = (0..xs.len()).collect();
    order.sort_by(|&a, &b| xs[a].total_cmp(&xs[b]));
    let y_descs = [
        "success rate",
        "detection rate",
        "false-alarm rate",
        "progress ratio",
    ];
    let titles = [
        "Success rate",
        "Detection rate",
        "False-alarm rate (runs)",
        "Mean progress ratio",
    ];
    let (width, height) = (1000u32, 700u32);
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (width, height)).into_drawing_area();
        root.fill(&WHITE).map_err(plot_err)?;
        let (plots, legend) = root.split_horizontally(width - LEGEND_WIDTH);
        let panels = plots.split_evenly((2, 2));
        for (m, area) in panels.iter().enumerate() {
            let vals: Vec<Vec<(f64, f64, f64)>> = r
                .points
                .iter()
                .map(|pol| pol.iter().map(|(_, s)| figures(s)[m]).collect())
                .collect();
            let (mut y0, mut y1) = (0.0f64, 1.05f64);
            if m == 3 {
                let (lo, hi) = vals
                    .iter()
                    .flatten()
                    .flat_map(|v| [v.0, v.2])
                    .filter(|x| x.is_finite())
                    .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), x| {
                        (a.min(x), b.max(x))
                    });
                if lo.is_finite() {
                    let pad = ((hi - lo) * 0.1).max(0.01);
                    (y0, y1) = (lo - pad, hi + pad);
                }
            }
            let mut c = ChartBuilder::on(area)
                .caption(format!("{} (95 % CI)", titles[m]), ("sans-serif", 16))
                .margin(10)
                .x_label_area_size(36)
                .y_label_area_size(50)
                .build_cartesian_2d(x0..x1, y0..y1)
                .map_err(plot_err)?;
            let (x_span, y_span) = (x1 - x0, y1 - y0);
            c.configure_mesh()
                .x_desc(x_desc.as_str())
                .y_desc(y_descs[m])
                .x_label_formatter(&|x| super::plots::tick(*x, x_span))
                .y_label_formatter(&|y| super::plots::tick(*y, y_span))
                .x_labels(8)
                .y_labels(6)
                .light_line_style(WHITE.mix(0.0))
                .draw()
                .map_err(plot_err)?;
            // policies side by side at a point, so their intervals do not overlap
            let step = if xs.len() > 1 {
                let mut d: Vec<f64> = order
                    .windows(2)
                    .map(|w| xs[w[1]] - xs[w[0]])
                    .filter(|d| *d > 0.0)
                    .collect();
                d.sort_by(f64::total_cmp);
                d.first().copied().unwrap_or(2.0 * pad)
            } else {
                2.0 * pad
            };
            for (k, _) in policies.iter().enumerate() {
                let col = color(k);
                let dx = (k as f64 - (np as f64 - 1.0) / 2.0) * step * 0.3 / np.max(1) as f64;
                let pts: Vec<(f64, (f64, f64, f64))> = order
                    .iter()
                    .map(|&p| (xs[p] + dx, vals[p][k]))
                    .filter(|(_, v)| v.1.is_finite())
                    .collect();
                c.draw_series(LineSeries::new(
                    pts.iter().map(|(x, v)| (*x, v.1)),
                    col.stroke_width(2),
                ))
                .map_err(plot_err)?;
                let m = marker(k);
                for (x, (lo, mid, hi)) in &pts {
                    if lo.is_finite() && hi.is_finite() {
                        c.draw_series(std::iter::once(PathElement::new(
                            vec![(*x, *lo), (*x, *hi)],
                            col.mix(0.7).stroke_width(1),
                        )))
                        .map_err(plot_err)?;
                    }
                    draw_marker(&mut c, (*x, *mid), m, 4, col)?;
                }
            }
        }
        let items: Vec<LegendItem> = policies
            .iter()
            .enumerate()
            .map(|(k, p)| LegendItem::new(p.name(), color(k), Line::Solid, marker(k)))
            .collect();
        legend_strip(&legend, &items)?;
        root.present().map_err(plot_err)?;
    }
    Ok(svg)
}

fn heat_map(sw: &Sweep, r: &CampaignResult) -> Result<String> {
    let (n0, n1) = (sw.lengths[0], sw.lengths[1]);
    let policies: Vec<Policy> = r.points[0].iter().map(|(p, _)| *p).collect();
    let np = policies.len().max(1);
    let cols = np.min(2);
    let rows = np.div_ceil(cols);
    let cell_w = (420 / n1.max(1)).clamp(30, 120) as u32;
    let cell_h = (300 / n0.max(1)).clamp(22, 80) as u32;
    let panel_w = 150 + cell_w * n1 as u32;
    let panel_h = 110 + cell_h * n0 as u32;
    // the colour bar's strip, right of the panels
    let bar_w = 110u32;
    let (width, height) = (panel_w * cols as u32 + bar_w, panel_h * rows as u32);
    let label = |p: usize, k: usize| crate::campaign::sweep::value_text(&sw.points[p].values[k]);
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (width, height)).into_drawing_area();
        root.fill(&WHITE).map_err(plot_err)?;
        let (grid, bar) = root.split_horizontally(width - bar_w);
        colour_bar(&bar, panel_h.min(height))?;
        let panels = grid.split_evenly((rows, cols));
        for (k, policy) in policies.iter().enumerate() {
            let area = &panels[k];
            let mut c = ChartBuilder::on(area)
                .caption(
                    format!("Success rate, {}", policy.name()),
                    ("sans-serif", 16),
                )
                .margin(10)
                .x_label_area_size(40)
                .y_label_area_size(90)
                .build_cartesian_2d(-0.5f64..(n1 as f64 - 0.5), -0.5f64..(n0 as f64 - 0.5))
                .map_err(plot_err)?;
            let xl = |x: &f64| {
                let j = x.round();
                if (x - j).abs() < 1e-6 && j >= 0.0 && (j as usize) < n1 {
                    label(j as usize, 1)
                } else {
                    String::new()
                }
            };
            let yl = |y: &f64| {
                let i = y.round();
                if (y - i).abs() < 1e-6 && i >= 0.0 && (i as usize) < n0 {
                    label(i as usize * n1, 0)
                } else {
                    String::new()
                }
            };
            c.configure_mesh()
                .disable_mesh()
                .x_labels(n1)
                .y_labels(n0)
                .x_label_formatter(&xl)
                .y_label_formatter(&yl)
                .x_desc(key_label(&sw.keys[1].name))
                .y_desc(key_label(&sw.keys[0].name))
                .draw()
                .map_err(plot_err)?;
            for i in 0..n0 {
                for j in 0..n1 {
                    let p = i * n1 + j;
                    let rate = r.points[p][k].1.success.rate;
                    let t = if rate.is_finite() { rate } else { 0.0 };
                    let fill = heat(t);
                    let (x, y) = (j as f64, i as f64);
                    c.draw_series(std::iter::once(Rectangle::new(
                        [(x - 0.5, y - 0.5), (x + 0.5, y + 0.5)],
                        fill.filled(),
                    )))
                    .map_err(plot_err)?;
                    let text = if rate.is_finite() {
                        format!("{rate:.2}")
                    } else {
                        "–".into()
                    };
                    let ink = if t > 0.55 { WHITE } else { BLACK };
                    let centred = plotters::style::text_anchor::Pos::new(
                        plotters::style::text_anchor::HPos::Center,
                        plotters::style::text_anchor::VPos::Center,
                    );
                    c.draw_series(std::iter::once(Text::new(
                        text,
                        (x, y),
                        ("sans-serif", 13).into_font().color(&ink).pos(centred),
                    )))
                    .map_err(plot_err)?;
                }
            }
        }
        root.present().map_err(plot_err)?;
    }
    Ok(svg)
}

/// The heat map's colour of a rate `t` in `[0, 1]`: white (0) to dark
/// blue (1).
fn heat(t: f64) -> RGBColor {
    let t = t.clamp(0.0, 1.0);
    let mix = |a: u8, b: u8| (a as f64 + (b as f64 - a as f64) * t).round() as u8;
    RGBColor(mix(255, 8), mix(255, 48), mix(255, 107))
}

/// The heat map's colour bar: success rate 0 (bottom) to 1 (top), ticked
/// every 0.2, in a strip `height` px tall.
fn colour_bar<DB: DrawingBackend>(
    area: &DrawingArea<DB, plotters::coord::Shift>,
    height: u32,
) -> Result<()> {
    let (top, bottom) = (50i32, height as i32 - 60);
    let (x0, x1) = (20i32, 40i32);
    let span = (bottom - top).max(10);
    let steps = 50;
    for i in 0..steps {
        let t0 = i as f64 / steps as f64;
        let y_hi = bottom - (span as f64 * (i + 1) as f64 / steps as f64).round() as i32;
        let y_lo = bottom - (span as f64 * i as f64 / steps as f64).round() as i32;
        area.draw(&Rectangle::new(
            [(x0, y_hi), (x1, y_lo)],
            heat(t0 + 0.5 / steps as f64).filled(),
        ))
        .map_err(plot_err)?;
    }
    area.draw(&Rectangle::new(
        [(x0, top), (x1, bottom)],
        BLACK.stroke_width(1),
    ))
    .map_err(plot_err)?;
    for j in 0..=5 {
        let t = j as f64 / 5.0;
        let y = bottom - (span as f64 * t).round() as i32;
        area.draw(&PathElement::new(
            vec![(x1, y), (x1 + 5, y)],
            BLACK.stroke_width(1),
        ))
        .map_err(plot_err)?;
        area.draw(&Text::new(
            format!("{t:.1}"),
            (x1 + 8, y - 6),
            ("sans-serif", 12).into_font(),
        ))
        .map_err(plot_err)?;
    }
    area.draw(&Text::new(
        "success rate",
        (4, top - 28),
        ("sans-serif", 13).into_font(),
    ))
    .map_err(plot_err)?;
    Ok(())
}

/// The points table of report.html: each point's values and, per policy,
/// success [95 % CI], detection rate, false-alarm rate and mean progress.
pub fn points_html(sw: &Sweep, r: &CampaignResult) -> String {
    let fmt = |x: f64| {
        if x.is_finite() {
            format!("{x:.3}")
        } else {
            "–".into()
        }
    };
    let mut head = String::from("<tr><th>point</th>");
    for k in &sw.keys {
        head += &format!("<th>{}</th>", html_escape(&key_label(&k.name)));
    }
    head += "<th>policy</th><th>success [95 % CI]</th><th>detection rate</th><th>false-alarm rate</th><th>mean progress</th></tr>\n";
    let mut body = String::new();
    for (p, pol) in r.points.iter().enumerate() {
        for (i, (policy, s)) in pol.iter().enumerate() {
            body += "<tr>";
            if i == 0 {
                let span = pol.len();
                body += &format!(
                    "<td rowspan=\"{span}\" class=\"num\"><a href=\"#point-{p}\">{p}</a></td>"
                );
                for v in &sw.points[p].values {
                    body += &format!(
                        "<td rowspan=\"{span}\" class=\"num\">{}</td>",
                        html_escape(&crate::campaign::sweep::value_text(v))
                    );
                }
            }
            body += &format!(
                "<td style=\"text-align:left\">{}</td><td class=\"num\">{} [{}, {}]</td><td class=\"num\">{}</td><td class=\"num\">{}</td><td class=\"num\">{}</td></tr>\n",
                html_escape(policy.name()),
                fmt(s.success.rate),
                fmt(s.success.ci_low),
                fmt(s.success.ci_high),
                fmt(s.detection.rate),
                fmt(s.false_alarm.rate),
                fmt(s.progress_ratio.mean),
            );
        }
    }
    format!(
        "<p>{} points ({} over {}); every point runs the same run indices on the same draws where the swept value does not enter them (paired). Each point has its own section below (the report's figures and tables of that point); points.csv, summary.csv and summary.json have every point.</p>\n<div class=\"wide\"><table>{head}{body}</table></div>\n",
        sw.points.len(),
        sw.mode.name(),
        sw.keys
            .iter()
            .map(|k| html_escape(&k.name))
            .collect::<Vec<_>>()
            .join(", ")
    )
}

#[cfg(test)]
mod tests {
    use super::key_label;

    #[test]
    fn sweep_axes_carry_units() {
        assert_eq!(key_label("fdi.r1"), "fdi.r1 [V]");
        assert_eq!(key_label("fdi.debounce"), "fdi.debounce [samples]");
        assert_eq!(
            key_label("noise.speed_std_rad_s"),
            "noise.speed_std_rad_s [rad/s]"
        );
        assert_eq!(key_label("faults.onset_s"), "faults.onset_s [s]");
        assert_eq!(key_label("vehicle.mass"), "vehicle.mass [kg]");
        assert_eq!(key_label("control.k_y"), "control.k_y");
    }
}
