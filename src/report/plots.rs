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

/// One legend entry: its text, colour, and whether its line is dashed
/// (`None`: a marker, drawn as a cross).
pub struct LegendItem {
    pub name: String,
    pub color: RGBColor,
    pub line: Option<bool>,
}

/// Draws `items` top down into `area` (a strip beside the plots).
pub fn legend_strip<DB: DrawingBackend>(
    area: &DrawingArea<DB, plotters::coord::Shift>,
    items: &[LegendItem],
) -> Result<()> {
    let e = |x: String| Error::plot("plot", x);
    for (k, it) in items.iter().enumerate() {
        let y = 40 + 20 * k as i32;
        match it.line {
            Some(dashed) => {
                if dashed {
                    for x0 in [6, 14] {
                        area.draw(&PathElement::new(
                            vec![(x0, y), (x0 + 5, y)],
                            it.color.stroke_width(2),
                        ))
                        .map_err(|x| e(x.to_string()))?;
                    }
                } else {
                    area.draw(&PathElement::new(
                        vec![(6, y), (24, y)],
                        it.color.stroke_width(2),
                    ))
                    .map_err(|x| e(x.to_string()))?;
                }
            }
            None => area
                .draw(&Cross::new((15, y), 5, it.color.stroke_width(2)))
                .map_err(|x| e(x.to_string()))?,
        }
        area.draw(&Text::new(
            it.name.clone(),
            (30, y - 7),
            ("sans-serif", 13).into_font(),
        ))
        .map_err(|x| e(x.to_string()))?;
    }
    Ok(())
}

/// The colour of series `k`.
pub fn color(k: usize) -> RGBColor {
    PALETTE[k % PALETTE.len()]
}

/// Draws `charts` stacked vertically into an SVG string; a chart of more
/// than one series has its legend in a strip to the right of its plot.
pub fn render(charts: &[Chart], width: u32, panel_height: u32) -> Result<String> {
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (width, panel_height * charts.len() as u32))
            .into_drawing_area();
        let e = |e: String| Error::plot("plot", e);
        root.fill(&WHITE).map_err(|x| e(x.to_string()))?;
        let panels = root.split_evenly((charts.len(), 1));
        for (chart, panel) in charts.iter().zip(panels.iter()) {
            let (area, legend) = if chart.series.len() > 1 {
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
            c.configure_mesh()
                .x_desc(chart.x_label.as_str())
                .y_desc(chart.y_label.as_str())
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
            if let Some(l) = legend {
                let items: Vec<LegendItem> = chart
                    .series
                    .iter()
                    .enumerate()
                    .map(|(k, s)| LegendItem {
                        name: s.name.clone(),
                        color: color(k),
                        line: Some(s.dashed),
                    })
                    .collect();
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

fn chart(title: &str, y_label: &str, series: Vec<Series>) -> Chart {
    Chart {
        title: title.into(),
        x_label: "t [s]".into(),
        y_label: y_label.into(),
        series,
    }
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
            chart("Leader: residual r1 (ARR1) per wheel", "r1 [V]", r1),
            chart("Leader: residual r2 (ARR2) per wheel", "r2 [N m]", r2),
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
            chart("X position of each vehicle", "X [m]", vehicles("X")),
            chart("Interdistance", "gap [m]", gaps),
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
            ),
            chart(
                "Traffic flow",
                "q [veh/h]",
                vec![series(r, "traffic.flow", "flow".into())],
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
    };
    out.write("trajectory.svg", render(&[traj], 900, 420)?.as_bytes())?;
    Ok(())
}
