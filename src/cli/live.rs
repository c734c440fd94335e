//! `platoon scenario NAME --realtime`: the scenario paced to the wall clock,
//! its state streamed as JSON lines, commands taken as JSON lines on stdin
//! or UDP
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
    /// Where commands come from: `-` (stdin) or `udp://HOST:PORT`.
    pub commands: String,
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

/// What a command is checked against when it is read: the platoon's size
/// and the run's horizon.
#[derive(Debug, Clone, Copy)]
pub struct Limits {
    pub vehicles: usize,
    pub horizon: f64,
}

/// A command line: `(at, action)`; `at` the simulated time it acts from
/// (`None`: as soon as it is read). The message says what is wrong, in the
/// command's own (1-based) terms. Everything that can be checked before the
/// command acts is checked here, against `lim`.
pub fn parse_command(line: &str, lim: Limits) -> Result<(Option<f64>, Action), String> {
    let r: Raw = serde_json::from_str(line).map_err(|e| format!("not a command: {e}"))?;
    let cmd = r.cmd.as_str();
    if let Some(at) = r.at {
        if !(at.is_finite() && at >= 0.0) {
            return Err(format!("{cmd}: \"at\": expected a time >= 0 s, got {at}"));
        }
    }
    let vehicle = |x: Option<usize>| -> Result<usize, String> {
        let n = x.ok_or_else(|| format!("{cmd}: needs \"vehicle\" (1 to {})", lim.vehicles))?;
        if !(1..=lim.vehicles).contains(&n) {
            return Err(format!(
                "{cmd}: \"vehicle\": {n} does not exist: 1 to {} (1-based)",
                lim.vehicles
            ));
        }
        Ok(n - 1)
    };
    let wheel = |x: Option<usize>| -> Result<usize, String> {
        let n = x.ok_or_else(|| format!("{cmd}: needs \"wheel\" (1 to 4)"))?;
        if !(1..=4).contains(&n) {
            return Err(format!(
                "{cmd}: \"wheel\": {n} does not exist: 1 to 4 (1-based)"
            ));
        }
        Ok(n - 1)
    };
    let a = match cmd {
        "voltage" => {
            let u = r.value.ok_or("voltage: needs \"value\" [V]")?;
            let max = platoon::model::params::MAX_VOLTAGE;
            if !(u.is_finite() && u.abs() <= max) {
                return Err(format!(
                    "voltage: \"value\": expected volts within +-{max} V, got {u}"
                ));
            }
            Action::Voltage(u)
        }
        "stop" => Action::Stop,
        "fault" => {
            let vehicle = vehicle(r.vehicle)?;
            let wheel = wheel(r.wheel)?;
            let c = r.component.as_deref().ok_or("fault: needs \"component\"")?;
            let component = Component::from_name(c).ok_or_else(|| {
                format!(
                    "fault: \"component\": unknown '{c}' (U_m, R_m, D_f:i, L_m, k, D_f:w, R_a, J_a, tau)"
                )
            })?;
            let mode = match r.mode.as_deref() {
                None | Some("bias") => SensorMode::Bias,
                Some("gain") => SensorMode::Gain,
                Some("stuck") => SensorMode::Stuck,
                Some(m) => {
                    return Err(format!(
                        "fault: \"mode\": unknown '{m}' (bias, gain, stuck)"
                    ))
                }
            };
            if let (Some(m), false) = (r.mode.as_deref(), component.is_sensor()) {
                return Err(format!(
                    "fault: \"mode\": '{m}' is for a sensor (D_f:i, D_f:w), not {c}: leave it out"
                ));
            }
            let magnitude = r.magnitude.ok_or("fault: needs \"magnitude\"")?;
            let range = component.magnitude_range(mode);
            if !range.contains(magnitude) {
                return Err(format!(
                    "fault: \"magnitude\": a {c} fault's magnitude must be in {range} ({}), got {magnitude}",
                    range.why
                ));
            }
            Action::Fault {
                vehicle,
                wheel,
                component,
                mode,
                magnitude,
            }
        }
        "clear_fault" => Action::ClearFault {
            vehicle: vehicle(r.vehicle)?,
            wheel: wheel(r.wheel)?,
        },
        other => {
            return Err(format!(
                "unknown cmd '{other}' (voltage, fault, clear_fault, stop)"
            ))
        }
    };
    Ok((r.at, a))
}

/// The command's own name, for messages.
fn cmd_name(a: &Action) -> &'static str {
    match a {
        Action::Voltage(_) => "voltage",
        Action::Fault { .. } => "fault",
        Action::ClearFault { .. } => "clear_fault",
        Action::Stop => "stop",
    }
}

/// A command read: where it came from (`stdin:LINE`, `udp:N`), when it
/// acts and what it does.
struct Command {
    origin: String,
    at: Option<f64>,
    action: Action,
}

/// Parses `text` (one or more lines) from `origin(line)`, sending the good
/// commands on `tx` and reporting the bad ones on stderr; false once the
/// receiver is gone.
fn feed(
    text: &str,
    origin: &dyn Fn(usize) -> String,
    lim: Limits,
    tx: &mpsc::Sender<Command>,
) -> bool {
    for (k, line) in text.lines().enumerate() {
        if line.trim().is_empty() {
            continue;
        }
        let origin = origin(k);
        match parse_command(line, lim) {
            Ok((at, action)) => {
                if let Some(at) = at.filter(|&at| at >= lim.horizon) {
                    eprintln!(
                        "warning: {origin}: {}: \"at\": {at} s is not before the run's horizon {} s: never applied",
                        cmd_name(&action),
                        lim.horizon
                    );
                    continue;
                }
                if tx.send(Command { origin, at, action }).is_err() {
                    return false;
                }
            }
            Err(m) => eprintln!("error: {origin}: {m}; ignored"),
        }
    }
    true
}

/// Where commands come from: `-` (stdin) or `udp://HOST:PORT` (a socket
/// bound there; each datagram one or more JSON lines).
enum Source {
    Stdin,
    Udp(std::net::UdpSocket),
}

impl Source {
    fn open(s: &str) -> Result<Source, Error> {
        if s == "-" {
            return Ok(Source::Stdin);
        }
        let addr = s.strip_prefix("udp://").ok_or_else(|| {
            Error::usage(format!("--commands '{s}': expected - or udp://HOST:PORT"))
        })?;
        let sock = std::net::UdpSocket::bind(addr)
            .map_err(|e| Error::usage(format!("--commands {s}: cannot bind {addr}: {e}")))?;
        Ok(Source::Udp(sock))
    }

    /// Reads commands on a thread of their own, into `tx`.
    fn spawn(self, lim: Limits, tx: mpsc::Sender<Command>) {
        std::thread::spawn(move || match self {
            Source::Stdin => {
                let stdin = std::io::stdin();
                for (k, line) in stdin.lock().lines().enumerate() {
                    let Ok(line) = line else { break };
                    if !feed(&line, &|_| format!("stdin:{}", k + 1), lim, &tx) {
                        break;
                    }
                }
            }
            Source::Udp(sock) => {
                let mut buf = vec![0u8; 65536];
                for n in 1.. {
                    let Ok(len) = sock.recv(&mut buf) else { break };
                    let Ok(text) = std::str::from_utf8(&buf[..len]) else {
                        eprintln!("error: udp:{n}: not UTF-8 text; ignored");
                        continue;
                    };
                    if !feed(text, &|_| format!("udp:{n}"), lim, &tx) {
                        break;
                    }
                }
            }
        });
    }
}

fn apply(sim: &mut PlatoonSim<f64>, a: &Action) -> Result<(), platoon::Invalid> {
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
    /// The socket, the `--stream` text, whether a send failed already.
    Udp(std::net::UdpSocket, String, bool),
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
        Ok(Sink::Udp(sock, s.to_string(), false))
    }
    fn send(&mut self, line: &str) {
        match self {
            Sink::Stdout(o) => {
                let mut o = o.lock();
                let _ = writeln!(o, "{line}");
                let _ = o.flush();
            }
            Sink::Udp(u, s, failed) => {
                // the run goes on without its listener; the first failure is said once
                if let Err(e) = u.send(line.as_bytes()) {
                    if !*failed {
                        eprintln!(
                            "warning: --stream {s}: sending a state line failed: {e}; the run goes on, further send errors are not reported"
                        );
                        *failed = true;
                    }
                }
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

/// Paces the state lines to the wall clock and keeps the lateness figures.
struct Pacer {
    start: Instant,
    speed: f64,
    /// The wall-clock time between two state lines [s].
    period: f64,
    ticks: u64,
    late_sum: f64,
    late_max: f64,
    overruns: u64,
}

impl Pacer {
    /// Sleeps to the deadline of simulated time `t`, then sends `line`.
    fn emit(&mut self, t: f64, sink: &mut Sink, line: &str) {
        let deadline = self.start + Duration::from_secs_f64(t / self.speed);
        let now = Instant::now();
        if now < deadline {
            std::thread::sleep(deadline - now);
        }
        let late = Instant::now()
            .saturating_duration_since(deadline)
            .as_secs_f64();
        self.ticks += 1;
        self.late_sum += late;
        self.late_max = self.late_max.max(late);
        self.overruns += (late > self.period) as u64;
        sink.send(line);
    }
}

/// Runs `spec` live (f64); the result as an offline run records it.
pub fn run(mut spec: ScenarioSpec, o: &LiveOptions) -> Result<ScenarioResult, Error> {
    if spec.name == ScenarioName::Stop {
        // live, the leader cruises until a stop command
        spec.run.lead = LeadProfile::constant(spec.run.params.platoon.u_lead);
    }
    let mut sink = Sink::open(&o.stream)?;
    let source = Source::open(&o.commands)?;
    if let Source::Udp(sock) = &source {
        let addr = sock
            .local_addr()
            .map_err(|e| Error::io(format!("--commands {}", o.commands), e))?;
        eprintln!("realtime: commands on udp://{addr}");
    }
    let lim = Limits {
        vehicles: spec.run.params.platoon.vehicles,
        horizon: spec.run.duration,
    };
    let (tx, rx) = mpsc::channel::<Command>();
    source.spawn(lim, tx);
    let dt = spec.run.dt;
    let every = ((1.0 / (o.rate * dt)).round() as u64).max(1);
    let mut pending: Vec<Command> = Vec::new();
    let mut pacer = Pacer {
        start: Instant::now(),
        speed: o.speed,
        period: every as f64 * dt / o.speed,
        ticks: 0,
        late_sum: 0.0,
        late_max: 0.0,
        overruns: 0,
    };
    let control = |sim: &mut PlatoonSim<f64>| {
        if sim.step_count().is_multiple_of(every) {
            // pace: this tick's state at its wall-clock deadline
            pacer.emit(sim.time(), &mut sink, &state_line(sim));
        }
        pending.extend(rx.try_iter());
        let t = sim.time();
        let mut keep = Vec::new();
        for c in pending.drain(..) {
            match c.at {
                Some(at) if at > t => keep.push(c),
                _ => {
                    let name = cmd_name(&c.action);
                    if let Some(at) = c.at.filter(|&at| at + 0.5 * dt < t) {
                        eprintln!(
                            "warning: {}: {name}: \"at\" {at} s read late: applied at t = {t} s",
                            c.origin
                        );
                    }
                    // parse_command checked what it could; what is left is said as is
                    if let Err(m) = apply(sim, &c.action) {
                        eprintln!("error: {}: {name}: {m}; ignored", c.origin);
                    }
                }
            }
        }
        pending = keep;
        true
    };
    let (result, sim) = record_controlled::<f64>(&spec, None, true, control);
    // the state at the horizon, paced and counted like the others
    pacer.emit(sim.time(), &mut sink, &state_line(&sim));
    eprintln!(
        "realtime: {} state lines at {} Hz, speed x{}: lateness mean {:.3} ms, worst {:.3} ms, {} overruns",
        pacer.ticks,
        o.rate,
        o.speed,
        1e3 * pacer.late_sum / pacer.ticks.max(1) as f64,
        1e3 * pacer.late_max,
        pacer.overruns
    );
    Ok(result)
}

#[cfg(test)]
mod tests {
    use super::*;

    const LIM: Limits = Limits {
        vehicles: 4,
        horizon: 90.0,
    };

    #[test]
    fn commands_parse_or_say_what_is_wrong() {
        let p = |l: &str| parse_command(l, LIM);
        assert_eq!(
            p(r#"{"cmd":"stop","at":55}"#),
            Ok((Some(55.0), Action::Stop))
        );
        assert_eq!(
            p(r#"{"cmd":"voltage","value":30}"#),
            Ok((None, Action::Voltage(30.0)))
        );
        assert_eq!(
            p(r#"{"cmd":"fault","vehicle":4,"wheel":2,"component":"U_m","magnitude":0.5}"#),
            Ok((
                None,
                Action::Fault {
                    vehicle: 3,
                    wheel: 1,
                    component: Component::Um,
                    mode: SensorMode::Bias,
                    magnitude: 0.5
                }
            ))
        );
        assert_eq!(
            p(
                r#"{"cmd":"fault","vehicle":1,"wheel":4,"component":"D_f:w","mode":"stuck","magnitude":0}"#
            ),
            Ok((
                None,
                Action::Fault {
                    vehicle: 0,
                    wheel: 3,
                    component: Component::SensorW,
                    mode: SensorMode::Stuck,
                    magnitude: 0.0
                }
            ))
        );
        let fault = |fields: &str| format!(r#"{{"cmd":"fault",{fields}}}"#);
        for (bad, says) in [
            ("not json".to_string(), "not a command"),
            (r#"{"cmd":"warp"}"#.into(), "unknown cmd"),
            (r#"{"cmd":"stop","at":-1}"#.into(), "stop: \"at\""),
            (r#"{"cmd":"voltage"}"#.into(), "value"),
            (
                r#"{"cmd":"voltage","value":1e6}"#.into(),
                "voltage: \"value\"",
            ),
            (
                fault(r#""vehicle":0,"wheel":1,"component":"U_m","magnitude":0.5"#),
                "\"vehicle\": 0 does not exist: 1 to 4",
            ),
            (
                fault(r#""vehicle":5,"wheel":1,"component":"U_m","magnitude":0.5"#),
                "\"vehicle\": 5 does not exist: 1 to 4",
            ),
            (
                fault(r#""vehicle":1,"wheel":9,"component":"U_m","magnitude":0.5"#),
                "\"wheel\": 9 does not exist: 1 to 4",
            ),
            (
                fault(r#""vehicle":1,"wheel":1,"component":"nope","magnitude":0.5"#),
                "\"component\"",
            ),
            (
                fault(r#""vehicle":1,"wheel":1,"component":"U_m","magnitude":3"#),
                "\"magnitude\"",
            ),
            (
                fault(r#""vehicle":1,"wheel":1,"component":"U_m","mode":"stuck","magnitude":0.5"#),
                "\"mode\": 'stuck' is for a sensor",
            ),
            (
                fault(r#""vehicle":1,"wheel":1,"component":"D_f:i","mode":"odd","magnitude":0.5"#),
                "\"mode\": unknown 'odd'",
            ),
            (
                r#"{"cmd":"clear_fault","vehicle":1}"#.into(),
                "clear_fault: needs \"wheel\"",
            ),
            (r#"{"cmd":"stop","extra":1}"#.into(), "unknown field"),
        ] {
            let e = p(&bad).unwrap_err();
            assert!(e.contains(says), "{bad}: {e}");
            assert!(!e.contains("0-based"), "{bad}: {e}");
        }
    }
}
