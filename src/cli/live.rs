//! `platoon scenario NAME --realtime`: the scenario paced to the wall clock,
//! its state streamed as JSON lines, commands taken as JSON lines on stdin
//! (docs/interface.md, "Live mode").

use platoon::faults::{Component, SensorMode};
use platoon::model::platoon::LeadProfile;
use platoon::sim::scenario::{record_controlled, ScenarioName, ScenarioResult, ScenarioSpec};
use platoon::sim::PlatoonSim;
use platoon::Error;
use std::io::{BufRead, Write};
use std::sync::mpsc;
use std::time::{Duration, Instant};

/// What `--realtime` was given.
pub struct LiveOptions {
    pub speed: f64,
    pub stream: String,
    pub rate: f64,
}

/// One command of the command channel.
#[derive(Debug, Clone, PartialEq)]
pub enum Action {
    Voltage(f64),
    Fault {
        vehicle: usize,
        wheel: usize,
        component: Component,
        mode: SensorMode,
        magnitude: f64,
    },
    ClearFault {
        vehicle: usize,
        wheel: usize,
    },
    Stop,
}

#[derive(serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct Raw {
    cmd: String,
    at: Option<f64>,
    value: Option<f64>,
    vehicle: Option<usize>,
    wheel: Option<usize>,
    component: Option<String>,
    mode: Option<String>,
    magnitude: Option<f64>,
}

/// A command line: `(at, action)`; `at` the simulated time it acts from
/// (`None`: as soon as it is read). The message says what is wrong.
pub fn parse_command(line: &str) -> Result<(Option<f64>, Action), String> {
    let r: Raw = serde_json::from_str(line).map_err(|e| format!("not a command: {e}"))?;
    if let Some(at) = r.at {
        if !(at.is_finite() && at >= 0.0) {
            return Err(format!("\"at\": expected a time >= 0 s, got {at}"));
        }
    }
    let need = |x: Option<usize>, what: &str| -> Result<usize, String> {
        let n = x.ok_or_else(|| format!("{}: needs \"{what}\" (1-based)", r.cmd))?;
        n.checked_sub(1)
            .ok_or_else(|| format!("\"{what}\": 1-based, got 0"))
    };
    let a = match r.cmd.as_str() {
        "voltage" => Action::Voltage(r.value.ok_or("voltage: needs \"value\" [V]")?),
        "stop" => Action::Stop,
        "fault" => {
            let c = r.component.as_deref().ok_or("fault: needs \"component\"")?;
            let component = Component::from_name(c).ok_or_else(|| {
                format!(
                    "\"component\": unknown '{c}' (U_m, R_m, D_f:i, L_m, k, D_f:w, R_a, J_a, tau)"
                )
            })?;
            let mode = match r.mode.as_deref() {
                None | Some("bias") => SensorMode::Bias,
                Some("gain") => SensorMode::Gain,
                Some("stuck") => SensorMode::Stuck,
                Some(m) => return Err(format!("\"mode\": unknown '{m}' (bias, gain, stuck)")),
            };
            Action::Fault {
                vehicle: need(r.vehicle, "vehicle")?,
                wheel: need(r.wheel, "wheel")?,
                component,
                mode,
                magnitude: r.magnitude.ok_or("fault: needs \"magnitude\"")?,
            }
        }
        "clear_fault" => Action::ClearFault {
            vehicle: need(r.vehicle, "vehicle")?,
            wheel: need(r.wheel, "wheel")?,
        },
        other => {
            return Err(format!(
                "unknown cmd '{other}' (voltage, fault, clear_fault, stop)"
            ))
        }
    };
    Ok((r.at, a))
}

fn apply(sim: &mut PlatoonSim<f64>, a: &Action) -> Result<(), String> {
    match *a {
        Action::Voltage(u) => sim.set_lead_voltage(u),
        Action::Stop => {
            sim.request_stop();
            Ok(())
        }
        Action::Fault {
            vehicle,
            wheel,
            component,
            mode,
            magnitude,
        } => sim.inject_fault(vehicle, wheel, component, mode, magnitude),
        Action::ClearFault { vehicle, wheel } => sim.clear_fault(vehicle, wheel),
    }
}

enum Sink {
    Stdout(std::io::Stdout),
    Udp(std::net::UdpSocket),
}

impl Sink {
    fn open(s: &str) -> Result<Sink, Error> {
        if s == "-" {
            return Ok(Sink::Stdout(std::io::stdout()));
        }
        let addr = s.strip_prefix("udp://").ok_or_else(|| {
            Error::usage(format!("--stream '{s}': expected - or udp://HOST:PORT"))
        })?;
        let sock = std::net::UdpSocket::bind("0.0.0.0:0")
            .and_then(|u| u.connect(addr).map(|_| u))
            .map_err(|e| Error::usage(format!("--stream {s}: {e}")))?;
        Ok(Sink::Udp(sock))
    }
    fn send(&mut self, line: &str) {
        match self {
            Sink::Stdout(o) => {
                let mut o = o.lock();
                let _ = writeln!(o, "{line}");
                let _ = o.flush();
            }
            Sink::Udp(u) => {
                let _ = u.send(line.as_bytes());
            }
        }
    }
}

/// The state line of the stream.
fn state_line(sim: &PlatoonSim<f64>) -> String {
    let n = sim.vehicles();
    let vehicles: Vec<serde_json::Value> = (0..n)
        .map(|v| {
            let (vx, _, _, _) = sim.body(v);
            let declared: Vec<usize> = (0..4)
                .filter(|&j| sim.declared_at(v, j).is_some())
                .map(|j| j + 1)
                .collect();
            serde_json::json!({
                "X": sim.x(v), "Y": sim.y(v), "vx": vx,
                "in_platoon": sim.in_platoon(v), "declared": declared,
            })
        })
        .collect();
    let gaps: Vec<Option<f64>> = (1..n)
        .map(|v| sim.predecessor(v).map(|p| sim.x(p) - sim.x(v)))
        .collect();
    serde_json::json!({"t": sim.time(), "vehicles": vehicles, "gaps": gaps}).to_string()
}

/// Runs `spec` live (f64); the result as an offline run records it.
pub fn run(mut spec: ScenarioSpec, o: &LiveOptions) -> Result<ScenarioResult, Error> {
    if spec.name == ScenarioName::Stop {
        // live, the leader cruises until a stop command
        spec.run.lead = LeadProfile::constant(spec.run.params.platoon.u_lead);
    }
    let mut sink = Sink::open(&o.stream)?;
    let (tx, rx) = mpsc::channel::<(Option<f64>, Action)>();
    std::thread::spawn(move || {
        let stdin = std::io::stdin();
        for (k, line) in stdin.lock().lines().enumerate() {
            let Ok(line) = line else { break };
            if line.trim().is_empty() {
                continue;
            }
            match parse_command(&line) {
                Ok(c) => {
                    if tx.send(c).is_err() {
                        break;
                    }
                }
                Err(m) => eprintln!("error: stdin:{}: {m}; ignored", k + 1),
            }
        }
    });
    let dt = spec.run.dt;
    let every = ((1.0 / (o.rate * dt)).round() as u64).max(1);
    let mut pending: Vec<(Option<f64>, Action)> = Vec::new();
    let start = Instant::now();
    let (mut ticks, mut late_sum, mut late_max, mut overruns) = (0u64, 0.0f64, 0.0f64, 0u64);
    let control = |sim: &mut PlatoonSim<f64>| {
        let k = sim.step_count();
        if k.is_multiple_of(every) {
            // pace: this tick's state at its wall-clock deadline
            let deadline = start + Duration::from_secs_f64(sim.time() / o.speed);
            let now = Instant::now();
            if now < deadline {
                std::thread::sleep(deadline - now);
            }
            let late = Instant::now()
                .saturating_duration_since(deadline)
                .as_secs_f64();
            ticks += 1;
            late_sum += late;
            late_max = late_max.max(late);
            overruns += (late > every as f64 * dt / o.speed) as u64;
            sink.send(&state_line(sim));
        }
        pending.extend(rx.try_iter());
        let t = sim.time();
        let mut keep = Vec::new();
        for (at, a) in pending.drain(..) {
            match at {
                Some(at) if at > t => keep.push((Some(at), a)),
                _ => {
                    if let Some(at) = at.filter(|&at| at + 0.5 * dt < t) {
                        eprintln!("warning: {a:?} for t = {at} s read late: applied at t = {t} s");
                    }
                    if let Err(m) = apply(sim, &a) {
                        eprintln!("error: {a:?}: {m}; ignored");
                    }
                }
            }
        }
        pending = keep;
        true
    };
    let (result, sim) = record_controlled::<f64>(&spec, None, true, control);
    // the state at the horizon
    sink.send(&state_line(&sim));
    eprintln!(
        "realtime: {ticks} state lines at {} Hz, speed x{}: lateness mean {:.3} ms, worst {:.3} ms, {overruns} overruns",
        o.rate,
        o.speed,
        1e3 * late_sum / ticks.max(1) as f64,
        1e3 * late_max
    );
    Ok(result)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn commands_parse_or_say_what_is_wrong() {
        assert_eq!(
            parse_command(r#"{"cmd":"stop","at":55}"#),
            Ok((Some(55.0), Action::Stop))
        );
        assert_eq!(
            parse_command(r#"{"cmd":"voltage","value":30}"#),
            Ok((None, Action::Voltage(30.0)))
        );
        assert_eq!(
            parse_command(
                r#"{"cmd":"fault","vehicle":1,"wheel":2,"component":"U_m","magnitude":0.5}"#
            ),
            Ok((
                None,
                Action::Fault {
                    vehicle: 0,
                    wheel: 1,
                    component: Component::Um,
                    mode: SensorMode::Bias,
                    magnitude: 0.5
                }
            ))
        );
        for (bad, says) in [
            ("not json", "not a command"),
            (r#"{"cmd":"warp"}"#, "unknown cmd"),
            (r#"{"cmd":"stop","at":-1}"#, "\"at\""),
            (r#"{"cmd":"voltage"}"#, "value"),
            (
                r#"{"cmd":"fault","vehicle":0,"wheel":1,"component":"U_m","magnitude":0.5}"#,
                "1-based",
            ),
            (
                r#"{"cmd":"fault","vehicle":1,"wheel":1,"component":"nope","magnitude":0.5}"#,
                "component",
            ),
            (r#"{"cmd":"clear_fault","vehicle":1}"#, "wheel"),
            (r#"{"cmd":"stop","extra":1}"#, "unknown field"),
        ] {
            let e = parse_command(bad).unwrap_err();
            assert!(e.contains(says), "{bad}: {e}");
        }
    }
}
