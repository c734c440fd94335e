//! `platoon scenario NAME`.

use platoon::sim::{run_scenario, ScenarioName, ScenarioResult, ScenarioSpec};
use platoon::{report, store, Error};
use std::path::PathBuf;

#[derive(clap::Args, Debug)]
pub struct ScenarioArgs {
    /// normal, faulty, reconfigured or stop (the seed paper's runs).
    #[arg(value_parser = ScenarioNames)]
    name: String,
    /// Output folder (default: a new folder under results/).
    #[arg(short, long)]
    out: Option<PathBuf>,
    /// Horizon [s] (default 60; 90 for stop).
    #[arg(long, allow_hyphen_values = true)]
    duration: Option<f64>,
    /// Integration step [s] (default 0.001).
    #[arg(long, allow_hyphen_values = true)]
    dt: Option<f64>,
    /// Working precision.
    #[arg(long, value_enum, default_value_t = super::PrecisionChoice::F64)]
    precision: super::PrecisionChoice,
    /// Skip the SVG plots.
    #[arg(long)]
    no_plots: bool,
    /// Lane keeping: every platoon member steers its front wheels by
    /// alpha = -(0.05 Y + 0.5 theta) [rad], limited to 0.1 rad either way,
    /// from its lateral offset Y [m] and heading theta [rad]; off by default
    /// (the paper's open-loop steering).
    #[arg(long)]
    lane_keeping: bool,
    /// Live mode: paced to the wall clock, the state streamed as JSON lines
    /// (--stream), commands read as JSON lines on stdin or UDP (--commands):
    /// {"cmd": "voltage", "value": V}, {"cmd": "fault", "vehicle": v,
    /// "wheel": j, "component": "U_m", "magnitude": d}, {"cmd":
    /// "clear_fault", ...}, {"cmd": "stop"}, each with an optional "at": t
    /// [s]; f64 only; files are written only with --out.
    #[arg(long)]
    realtime: bool,
    /// With --realtime: simulated seconds per wall-clock second (default 1).
    #[arg(long, requires = "realtime", value_parser = super::positive_f64, allow_hyphen_values = true)]
    speed: Option<f64>,
    /// With --realtime: where the state lines go, - (stdout, the default) or udp://HOST:PORT.
    #[arg(long, requires = "realtime")]
    stream: Option<String>,
    /// With --realtime: where commands come from, - (stdin, the default) or
    /// udp://HOST:PORT (a socket bound there, each datagram one or more JSON
    /// lines; port 0 picks a free port, said on stderr).
    #[arg(long, requires = "realtime")]
    commands: Option<String>,
    /// With --realtime: state lines per simulated second (default 10).
    #[arg(long, requires = "realtime", value_parser = super::positive_f64, allow_hyphen_values = true)]
    rate: Option<f64>,
}

pub fn run(a: ScenarioArgs) -> Result<(), Error> {
    let name = ScenarioName::parse(&a.name)?;
    let mut spec = ScenarioSpec::seed(name);
    if let Some(d) = a.duration {
        spec.run.duration = d;
    }
    if let Some(dt) = a.dt {
        spec.run.dt = dt;
        spec.output_period = spec.output_period.max(dt);
        spec.run.diag_period = spec.run.diag_period.max(dt);
    }
    if a.lane_keeping {
        spec.run.lateral = Some(platoon::model::platoon::LateralControl::default());
    }
    spec.validate()?;
    if let Some(out) = &a.out {
        store::check_out_dir(out)?;
    }
    info!(
        "scenario {}: {} vehicles, {} s, dt {} s, {}{}",
        name.name(),
        spec.run.params.platoon.vehicles,
        spec.run.duration,
        spec.run.dt,
        a.precision.name(),
        if a.lane_keeping { ", lane keeping" } else { "" }
    );
    if let Some(dir) = &a.out {
        store::check_out_free(dir)?;
    }
    if a.realtime {
        if a.precision != super::PrecisionChoice::F64 {
            return Err(Error::usage(
                "--realtime runs in f64: leave out --precision f32",
            ));
        }
        let o = super::live::LiveOptions {
            speed: a.speed.unwrap_or(1.0),
            stream: a.stream.unwrap_or_else(|| "-".into()),
            commands: a.commands.unwrap_or_else(|| "-".into()),
            rate: a.rate.unwrap_or(10.0),
        };
        if o.rate * spec.run.dt > 1.0 {
            return Err(Error::usage(format!(
                "--rate {} Hz: at most one state line per step (1 / --dt = {} Hz)",
                o.rate,
                1.0 / spec.run.dt
            )));
        }
        let result = super::live::run(spec, &o)?;
        if let Some(dir) = &a.out {
            let dir = report::scenario::write_scenario(&result, dir, !a.no_plots)?;
            info!("results in {}", dir.display());
        }
        return Ok(());
    }
    let t = std::time::Instant::now();
    let result = match a.precision {
        super::PrecisionChoice::F32 => run_scenario::<f32>(&spec)?,
        super::PrecisionChoice::F64 => run_scenario::<f64>(&spec)?,
    };
    detail!("timing: {:.3} s simulating", t.elapsed().as_secs_f64());
    let t = std::time::Instant::now();
    let dir = a.out.unwrap_or_else(|| store::default_out_dir(name.name()));
    let dir = report::scenario::write_scenario(&result, &dir, !a.no_plots)?;
    detail!(
        "timing: {:.3} s writing {}",
        t.elapsed().as_secs_f64(),
        dir.display()
    );
    print_summary(&result, &dir);
    Ok(())
}

fn print_summary(r: &ScenarioResult, dir: &std::path::Path) {
    println!("scenario {}: outcome {}", r.name.name(), r.outcome.name());
    let xs: Vec<String> = r.final_x.iter().map(|x| format!("{x:.2}")).collect();
    println!("  final X [m]: {}", xs.join(", "));
    println!(
        "  progress ratio {:.4} (fault-free leader distance {:.2} m)",
        r.mission.progress_ratio, r.reference_distance
    );
    match r.detections.first() {
        Some(d) => println!(
            "  first detection: vehicle {} wheel {} {} at t = {:.3} s ({} residual crossings in all)",
            d.vehicle,
            d.wheel,
            d.residual,
            d.t,
            r.detections.len()
        ),
        None => println!("  no residual crossed its threshold"),
    }
    for c in &r.reconfigurations {
        if c.removed {
            println!(
                "  reconfiguration: case {} at t = {:.3} s: vehicle {} removed",
                c.case, c.t, c.vehicle
            );
        } else {
            println!(
                "  reconfiguration: case {} at t = {:.3} s: vehicle {} wheels {:?} freed",
                c.case, c.t, c.vehicle, c.wheels_freed
            );
        }
    }
    if let Some((t, a, b)) = r.monitor.collision {
        println!("  collision between vehicles {a} and {b} at t = {t:.2} s");
    }
    if let Some((t, v)) = r.monitor.lane_departure {
        println!("  vehicle {v} left the lane at t = {t:.2} s");
    }
    println!("  results in {}", dir.display());
}

/// The scenario argument: any text (checked by `ScenarioName::parse`, whose
/// message lists the names), offering the names to shell completion.
#[derive(Clone)]
struct ScenarioNames;

impl clap::builder::TypedValueParser for ScenarioNames {
    type Value = String;

    fn parse_ref(
        &self,
        _cmd: &clap::Command,
        _arg: Option<&clap::Arg>,
        value: &std::ffi::OsStr,
    ) -> Result<String, clap::Error> {
        Ok(value.to_string_lossy().into_owned())
    }

    fn possible_values(
        &self,
    ) -> Option<Box<dyn Iterator<Item = clap::builder::PossibleValue> + '_>> {
        Some(Box::new(
            ScenarioName::ALL
                .into_iter()
                .map(|n| clap::builder::PossibleValue::new(n.name())),
        ))
    }
}
