//! SVG plots (plotters' SVG backend: no system fonts needed).
//!
//! For a scenario, what the paper's Figs. 9-11 show: leader voltages,
//! residuals with thresholds, positions and gaps, speeds, density and flow, and
//! the leader's trajectory in the road plane.

use crate::sim::ScenarioResult;
use crate::store::OutputDir;
use crate::{Error, Result};
use plotters::prelude::*;

/// One line of a chart.
pub struct Series {
    pub name: String,
    pub points: Vec<(f64, f64)>,
    pub dashed: bool,
}

/// One panel.
pub struct Chart {
    pub title: String,
    pub x_label: String,
    pub y_label: String,
    pub series: Vec<Series>,
    /// Events drawn as vertical dashed lines (a time chart's fault onsets
    /// and declarations).
    pub vlines: Vec<VLine>,
}

const MAX_POINTS: usize = 1500;

fn decimate(p: &[(f64, f64)]) -> Vec<(f64, f64)> {
    if p.len() <= MAX_POINTS {
        return p.to_vec();
    }
    // keep the min and max of each bucket so that peaks survive
    let bucket = p.len().div_ceil(MAX_POINTS / 2);
    let mut out = Vec::with_capacity(MAX_POINTS + 2);
    for chunk in p.chunks(bucket) {
        let lo = chunk.iter().min_by(|a, b| a.1.total_cmp(&b.1)).unwrap();
        let hi = chunk.iter().max_by(|a, b| a.1.total_cmp(&b.1)).unwrap();
        if lo.0 <= hi.0 {
            out.extend([*lo, *hi]);
        } else {
            out.extend([*hi, *lo]);
        }
    }
    out
}

fn range(vals: impl Iterator<Item = f64>) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in vals.filter(|v| v.is_finite()) {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    if !lo.is_finite() {
        return (0.0, 1.0);
    }
    let pad = ((hi - lo) * 0.05).max(1e-9 + lo.abs() * 1e-6);
    (lo - pad, hi + pad)
}

const PALETTE: [RGBColor; 8] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
];

/// Width of the legend strip beside a plot [px]: legends sit there, never
/// over the data.
pub const LEGEND_WIDTH: u32 = 170;

/// How a series' line is drawn.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Line {
    None,
    Solid,
    Dashed,
    Dotted,
}

/// A series' marker.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Marker {
    None,
    Dot,
    Ring,
    Square,
    Triangle,
    Cross,
}

/// The marker of series `k` (a different shape per series, so that
/// series that coincide stay told apart).
pub fn marker(k: usize) -> Marker {
    [Marker::Dot, Marker::Square, Marker::Triangle, Marker::Ring][k % 4]
}

/// The line of series `k`: solid, then dashed, then dotted.
pub fn line(k: usize) -> Line {
    [Line::Solid, Line::Dashed, Line::Dotted][k % 3]
}

/// One legend entry: its text, colour, line and marker, drawn as in the
/// plot.
pub struct LegendItem {
    pub name: String,
    pub color: RGBColor,
    pub line: Line,
    pub marker: Marker,
}

impl LegendItem {
    pub fn new(name: impl Into<String>, color: RGBColor, line: Line, marker: Marker) -> Self {
        LegendItem {
            name: name.into(),
            color,
            line,
            marker,
        }
    }
}

/// Draws marker `m` of `size` [px] centred on `at` (a coordinate of `c`).
pub fn draw_marker<DB, CT>(
    c: &mut ChartContext<'_, DB, CT>,
    at: CT::From,
    m: Marker,
    size: i32,
    col: RGBColor,
) -> Result<()>
where
    DB: DrawingBackend,
    CT: CoordTranslate,
    CT::From: Clone + 'static,
{
    let e = |x: String| Error::plot("plot", x);
    let filled = col.filled();
    let stroke = col.stroke_width(2);
    let r = match m {
        Marker::None => return Ok(()),
        Marker::Dot => c.draw_series(std::iter::once(
            EmptyElement::at(at) + Circle::new((0, 0), size, filled),
        )),
        Marker::Ring => c.draw_series(std::iter::once(
            EmptyElement::at(at) + Circle::new((0, 0), size, stroke),
        )),
        Marker::Square => c.draw_series(std::iter::once(
            EmptyElement::at(at) + Rectangle::new([(-size, -size), (size, size)], filled),
        )),
        Marker::Triangle => c.draw_series(std::iter::once(
            EmptyElement::at(at) + TriangleMarker::new((0, 0), size + 1, filled),
        )),
        Marker::Cross => c.draw_series(std::iter::once(
            EmptyElement::at(at) + Cross::new((0, 0), size, stroke),
        )),
    };
    r.map(|_| ()).map_err(|x| e(x.to_string()))
}

/// Draws `pts` joined by line `l` (nothing for [`Line::None`]).
pub fn draw_line<DB, CT>(
    c: &mut ChartContext<'_, DB, CT>,
    pts: Vec<CT::From>,
    l: Line,
    style: ShapeStyle,
) -> Result<()>
where
    DB: DrawingBackend,
    CT: CoordTranslate,
    CT::From: Clone + 'static,
{
    let e = |x: String| Error::plot("plot", x);
    let r = match l {
        Line::None => return Ok(()),
        Line::Solid => c.draw_series(LineSeries::new(pts, style)),
        Line::Dashed => c.draw_series(DashedLineSeries::new(pts, 7, 4, style)),
        Line::Dotted => c.draw_series(DashedLineSeries::new(pts, 2, 3, style)),
    };
    r.map(|_| ()).map_err(|x| e(x.to_string()))
}

/// Draws `items` top down into `area` (a strip beside the plots), each
/// with the line and marker its series has in the plot.
pub fn legend_strip<DB: DrawingBackend>(
    area: &DrawingArea<DB, plotters::coord::Shift>,
    items: &[LegendItem],
) -> Result<()> {
    let e = |x: String| Error::plot("plot", x);
    for (k, it) in items.iter().enumerate() {
        let y = 40 + 20 * k as i32;
        let stroke = it.color.stroke_width(2);
        let segments: &[(i32, i32)] = match it.line {
            Line::None => &[],
            Line::Solid => &[(4, 26)],
            Line::Dashed => &[(2, 9), (13, 20), (24, 27)],
            Line::Dotted => &[(3, 5), (8, 10), (13, 15), (18, 20), (23, 25)],
        };
        for &(a, b) in segments {
            area.draw(&PathElement::new(vec![(a, y), (b, y)], stroke))
                .map_err(|x| e(x.to_string()))?;
        }
        let at = (15, y);
        let r = match it.marker {
            Marker::None => Ok(()),
            Marker::Dot => area.draw(&Circle::new(at, 4, it.color.filled())),
            Marker::Ring => area.draw(&Circle::new(at, 5, stroke)),
            Marker::Square => area.draw(&Rectangle::new(
                [(at.0 - 4, at.1 - 4), (at.0 + 4, at.1 + 4)],
                it.color.filled(),
            )),
            Marker::Triangle => area.draw(&TriangleMarker::new(at, 5, it.color.filled())),
            Marker::Cross => area.draw(&Cross::new(at, 5, stroke)),
        };
        r.map_err(|x| e(x.to_string()))?;
        area.draw(&Text::new(
            it.name.clone(),
            (32, y - 7),
            ("sans-serif", 13).into_font(),
        ))
        .map_err(|x| e(x.to_string()))?;
    }
    Ok(())
}

/// An axis tick's text: as many decimals as the axis' `span` needs (a
/// fortieth of it shown to two significant digits), trailing zeros dropped,
/// never `-0`; very large or small magnitudes in scientific notation.
pub fn tick(x: f64, span: f64) -> String {
    if !x.is_finite() {
        return String::new();
    }
    let span = if span.is_finite() && span > 0.0 {
        span
    } else {
        x.abs().max(1.0)
    };
    let scale = x.abs().max(span);
    if !(1e-4..1e6).contains(&scale) {
        if x.abs() < span * 1e-9 {
            return "0".into();
        }
        let s = format!("{x:.2e}");
        let (m, exp) = s.split_once('e').unwrap_or((&s, "0"));
        let m = trim_zeros(m);
        return format!("{m}e{exp}");
    }
    let step = span / 40.0;
    let decimals = if step >= 1.0 {
        0
    } else {
        ((-step.log10()).ceil() as usize + 1).min(10)
    };
    let s = trim_zeros(&format!("{x:.decimals$}"));
    if s == "-0" {
        "0".into()
    } else {
        s
    }
}

fn trim_zeros(s: &str) -> String {
    if s.contains('.') {
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        s.to_string()
    }
}

/// A vertical marker on a time chart: an event at `x`, labelled.
pub struct VLine {
    pub x: f64,
    pub label: String,
    pub color: RGBColor,
    /// The legend's text for this kind of marker (shared by markers of the
    /// same kind: the legend shows each text once).
    pub kind: &'static str,
}

/// The colour of series `k`.
pub fn color(k: usize) -> RGBColor {
    PALETTE[k % PALETTE.len()]
}

/// Draws `charts` stacked vertically into an SVG string; a chart of more
/// than one series (or with vertical markers) has its legend in a strip to
/// the right of its plot.
pub fn render(charts: &[Chart], width: u32, panel_height: u32) -> Result<String> {
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (width, panel_height * charts.len() as u32))
            .into_drawing_area();
        let e = |e: String| Error::plot("plot", e);
        root.fill(&WHITE).map_err(|x| e(x.to_string()))?;
        let panels = root.split_evenly((charts.len(), 1));
        for (chart, panel) in charts.iter().zip(panels.iter()) {
            let (area, legend) = if chart.series.len() > 1 || !chart.vlines.is_empty() {
                let (a, l) = panel.split_horizontally(width.saturating_sub(LEGEND_WIDTH));
                (a, Some(l))
            } else {
                (panel.clone(), None)
            };
            let series: Vec<(&Series, Vec<(f64, f64)>)> = chart
                .series
                .iter()
                .map(|s| (s, decimate(&s.points)))
                .collect();
            let (x0, x1) = range(series.iter().flat_map(|(_, p)| p.iter().map(|q| q.0)));
            let (y0, y1) = range(series.iter().flat_map(|(_, p)| p.iter().map(|q| q.1)));
            let mut c = ChartBuilder::on(&area)
                .caption(&chart.title, ("sans-serif", 18))
                .margin(12)
                .x_label_area_size(40)
                .y_label_area_size(70)
                .build_cartesian_2d(x0..x1, y0..y1)
                .map_err(|x| e(x.to_string()))?;
            let (xs, ys) = (x1 - x0, y1 - y0);
            c.configure_mesh()
                .x_desc(chart.x_label.as_str())
                .y_desc(chart.y_label.as_str())
                .x_label_formatter(&|x| tick(*x, xs))
                .y_label_formatter(&|y| tick(*y, ys))
                .light_line_style(WHITE.mix(0.0))
                .draw()
                .map_err(|x| e(x.to_string()))?;
            for (k, (s, pts)) in series.iter().enumerate() {
                let color = PALETTE[k % PALETTE.len()];
                let style = color.stroke_width(if s.dashed { 1 } else { 2 });
                let pts: Vec<_> = pts
                    .iter()
                    .copied()
                    .filter(|p| p.0.is_finite() && p.1.is_finite())
                    .collect();
                if s.dashed {
                    c.draw_series(DashedLineSeries::new(pts, 6, 4, style))
                } else {
                    c.draw_series(LineSeries::new(pts, style))
                }
                .map_err(|x| e(x.to_string()))?;
            }
            // each kind's labels on their own line, so that an onset and
            // its declaration at the same time stay legible
            let mut kinds_seen: Vec<&str> = Vec::new();
            for v in chart.vlines.iter().filter(|v| v.x >= x0 && v.x <= x1) {
                let row = match kinds_seen.iter().position(|k| *k == v.kind) {
                    Some(i) => i,
                    None => {
                        kinds_seen.push(v.kind);
                        kinds_seen.len() - 1
                    }
                };
                c.draw_series(DashedLineSeries::new(
                    vec![(v.x, y0), (v.x, y1)],
                    5,
                    3,
                    v.color.stroke_width(1),
                ))
                .map_err(|x| e(x.to_string()))?;
                c.draw_series(std::iter::once(Text::new(
                    v.label.clone(),
                    (v.x, y1 - (y1 - y0) * 0.06 * row as f64),
                    ("sans-serif", 11).into_font().color(&v.color),
                )))
                .map_err(|x| e(x.to_string()))?;
            }
            if let Some(l) = legend {
                let mut items: Vec<LegendItem> = chart
                    .series
                    .iter()
                    .enumerate()
                    .map(|(k, s)| {
                        let l = if s.dashed { Line::Dashed } else { Line::Solid };
                        LegendItem::new(s.name.clone(), color(k), l, Marker::None)
                    })
                    .collect();
                let mut kinds: Vec<(&str, RGBColor)> = Vec::new();
                for v in &chart.vlines {
                    if !kinds.iter().any(|(k, _)| *k == v.kind) {
                        kinds.push((v.kind, v.color));
                    }
                }
                for (k, c) in kinds {
                    items.push(LegendItem::new(k, c, Line::Dashed, Marker::None));
                }
                legend_strip(&l, &items)?;
            }
        }
        root.present().map_err(|x| e(x.to_string()))?;
    }
    Ok(svg)
}

fn col(r: &ScenarioResult, name: &str) -> Vec<f64> {
    r.timeseries.column(name).unwrap_or_default()
}

fn series(r: &ScenarioResult, name: &str, label: String) -> Series {
    let t = col(r, "t");
    Series {
        name: label,
        points: t.into_iter().zip(col(r, name)).collect(),
        dashed: false,
    }
}

fn hline(r: &ScenarioResult, y: f64, label: &str) -> Series {
    let t = col(r, "t");
    let (a, b) = (
        t.first().copied().unwrap_or(0.0),
        t.last().copied().unwrap_or(1.0),
    );
    Series {
        name: label.into(),
        points: vec![(a, y), (b, y)],
        dashed: true,
    }
}

fn chart(title: &str, y_label: &str, series: Vec<Series>, r: &ScenarioResult) -> Chart {
    Chart {
        title: title.into(),
        x_label: "t [s]".into(),
        y_label: y_label.into(),
        series,
        vlines: events(r),
    }
}

/// The scenario's events on a time axis: each fault's onset and each
/// wheel's declaration as faulty (the detection that acts), labelled with
/// vehicle and wheel (`v1w2`).
pub fn events(r: &ScenarioResult) -> Vec<VLine> {
    let mut out: Vec<VLine> = r
        .spec
        .run
        .faults
        .iter()
        .map(|f| VLine {
            x: f.onset_s,
            label: format!("v{}w{} {}", f.vehicle + 1, f.wheel + 1, f.component.name()),
            color: RGBColor(200, 30, 30),
            kind: "fault onset",
        })
        .collect();
    out.extend(r.declarations.iter().map(|d| VLine {
        x: d.t,
        label: format!("v{}w{}", d.vehicle, d.wheel),
        color: RGBColor(40, 40, 40),
        kind: "declared faulty",
    }));
    out
}

/// Writes the scenario plots into the staging folder.
pub fn scenario_plots(r: &ScenarioResult, out: &OutputDir) -> Result<()> {
    let n = r.spec.run.params.platoon.vehicles;
    let th = r.spec.run.thresholds;
    let wheels = |q: &str| {
        (1..=4)
            .map(|j| series(r, &format!("veh1.wheel{j}.{q}"), format!("wheel {j}")))
            .collect()
    };
    let vehicles = |q: &str| {
        (1..=n)
            .map(|v| series(r, &format!("veh{v}.{q}"), format!("vehicle {v}")))
            .collect()
    };

    let volts = render(
        &[chart(
            "Leader: applied voltage per wheel",
            "U [V]",
            wheels("U"),
            r,
        )],
        900,
        360,
    )?;
    out.write("voltages.svg", volts.as_bytes())?;

    let mut r1: Vec<Series> = wheels("r1");
    r1.push(hline(r, th.r1, "+threshold"));
    r1.push(hline(r, -th.r1, "-threshold"));
    let mut r2: Vec<Series> = wheels("r2");
    r2.push(hline(r, th.r2, "+threshold"));
    r2.push(hline(r, -th.r2, "-threshold"));
    let res = render(
        &[
            chart("Leader: residual r1 (ARR1) per wheel", "r1 [V]", r1, r),
            chart("Leader: residual r2 (ARR2) per wheel", "r2 [N m]", r2, r),
        ],
        900,
        340,
    )?;
    out.write("residuals.svg", res.as_bytes())?;

    let gaps: Vec<Series> = (1..n)
        .map(|v| series(r, &format!("gap{v}"), format!("gap {v}: X{v} - X{}", v + 1)))
        .chain(std::iter::once(hline(
            r,
            r.spec.run.params.platoon.s_ref,
            "s_ref",
        )))
        .collect();
    let pos = render(
        &[
            chart("X position of each vehicle", "X [m]", vehicles("X"), r),
            chart("Interdistance", "gap [m]", gaps, r),
        ],
        900,
        340,
    )?;
    out.write("positions.svg", pos.as_bytes())?;

    let speeds = render(
        &[chart(
            "Longitudinal speed of each vehicle",
            "vx [m/s]",
            vehicles("vx"),
            r,
        )],
        900,
        360,
    )?;
    out.write("speeds.svg", speeds.as_bytes())?;

    let traffic = render(
        &[
            chart(
                "Traffic density",
                "rho [veh/km]",
                vec![series(r, "traffic.density", "density".into())],
                r,
            ),
            chart(
                "Traffic flow",
                "q [veh/h]",
                vec![series(r, "traffic.flow", "flow".into())],
                r,
            ),
        ],
        900,
        300,
    )?;
    out.write("traffic.svg", traffic.as_bytes())?;

    let (x, y) = (col(r, "veh1.X"), col(r, "veh1.Y"));
    let half_lane = 0.5 * r.spec.run.params.platoon.lane_width;
    let (xa, xb) = range(x.iter().copied());
    let traj = Chart {
        title: "Leader trajectory in the road plane".into(),
        x_label: "X [m]".into(),
        y_label: "Y [m]".into(),
        series: vec![
            Series {
                name: "vehicle 1".into(),
                points: x.into_iter().zip(y).collect(),
                dashed: false,
            },
            Series {
                name: "lane edge".into(),
                points: vec![(xa, half_lane), (xb, half_lane)],
                dashed: true,
            },
            Series {
                name: "lane edge ".into(),
                points: vec![(xa, -half_lane), (xb, -half_lane)],
                dashed: true,
            },
        ],
        vlines: Vec::new(),
    };
    out.write("trajectory.svg", render(&[traj], 900, 420)?.as_bytes())?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::tick;

    #[test]
    fn ticks_drop_trailing_zeros_and_never_read_minus_zero() {
        assert_eq!(tick(350.0, 100.0), "350");
        assert_eq!(tick(-0.0, 1.0), "0");
        assert_eq!(tick(-1e-17, 1.0), "0");
        assert_eq!(tick(0.30000000000000004, 1.0), "0.3");
        assert_eq!(tick(0.25, 1.0), "0.25");
        assert_eq!(tick(12.5, 20.0), "12.5");
        assert_eq!(tick(2.0, 0.02), "2");
        assert_eq!(tick(2.005, 0.02), "2.005");
        assert_eq!(tick(1.5e-5, 1e-5), "1.5e-5");
        assert_eq!(tick(2.0e6, 1e6), "2e6");
    }
}
