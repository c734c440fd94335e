//! `platoon scenario NAME --realtime` (issue 18): the stop scenario driven
//! through the command channel (stdin), at a high --speed, ends in the
//! offline `stop`'s state to the bit (the command says when it acts).

use crate::common::{platoon_in, tree};
use std::io::{BufRead, BufReader, Write};
use std::process::{Command, Stdio};
use std::time::Duration;

#[test]
fn stop_through_the_command_channel_is_the_offline_stop() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let off = platoon_in(
        d,
        &["-q", "scenario", "stop", "--no-plots", "--out", "off"],
        &[],
        None,
    );
    assert!(
        off.status.success(),
        "{}",
        String::from_utf8_lossy(&off.stderr)
    );
    // malformed lines are reported and skipped; the run goes on
    let commands = b"not json\n{\"cmd\":\"warp\"}\n{\"cmd\":\"stop\",\"at\":55}\n";
    let args = [
        "-q",
        "scenario",
        "stop",
        "--realtime",
        "--speed",
        "2000",
        "--rate",
        "2",
        "--no-plots",
        "--out",
        "live",
    ];
    let live = platoon_in(d, &args, &[], Some(commands));
    let err = String::from_utf8_lossy(&live.stderr);
    assert!(live.status.success(), "{err}");
    assert!(
        err.contains("stdin:1:") && err.contains("stdin:2:") && err.contains("unknown cmd 'warp'"),
        "{err}"
    );
    assert!(
        err.contains("realtime: 181 state lines") && err.contains("lateness mean"),
        "every line the stream had, the horizon's included: {err}"
    );
    let a = std::fs::read(d.join("off/timeseries.csv")).unwrap();
    let b = std::fs::read(d.join("live/timeseries.csv")).unwrap();
    assert!(
        a == b,
        "the live stop's time series differs from the offline one"
    );
    // the stream: one JSON line per 0.5 s, from t = 0 to the horizon
    let out = String::from_utf8_lossy(&live.stdout);
    let lines: Vec<serde_json::Value> = out
        .lines()
        .map(|l| serde_json::from_str(l).expect("a JSON line"))
        .collect();
    assert_eq!(lines.len(), 181, "{}", lines.len());
    assert_eq!(lines[180]["t"], 90.0);
    assert_eq!(lines[0]["t"], 0.0);
    assert_eq!(lines[0]["vehicles"].as_array().unwrap().len(), 4);
    assert!(
        lines[180]["vehicles"][0]["vx"].as_f64().unwrap().abs() < 0.5,
        "stopped"
    );
    // without the stop command the leader cruises on
    let cruise = platoon_in(
        d,
        &[
            "-q",
            "scenario",
            "stop",
            "--realtime",
            "--speed",
            "2000",
            "--rate",
            "1",
            "--duration",
            "60",
            "--out",
            "cruise",
            "--no-plots",
        ],
        &[],
        Some(b""),
    );
    assert!(cruise.status.success());
    let lines: Vec<serde_json::Value> = String::from_utf8_lossy(&cruise.stdout)
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert!(lines.last().unwrap()["vehicles"][0]["vx"].as_f64().unwrap() > 5.0);
}

#[test]
fn realtime_flags_are_checked() {
    let dir = tempfile::tempdir().unwrap();
    let before = tree(dir.path());
    for (args, says) in [
        (&["scenario", "stop", "--speed", "2"][..], "--realtime"),
        (
            &["scenario", "stop", "--realtime", "--speed", "0"][..],
            "--speed",
        ),
        (
            &["scenario", "stop", "--realtime", "--speed", "-1"][..],
            "--speed",
        ),
        (
            &["scenario", "stop", "--realtime", "--rate", "5000"][..],
            "--rate",
        ),
        (
            &["scenario", "stop", "--realtime", "--stream", "tcp://x"][..],
            "--stream",
        ),
        (
            &["scenario", "stop", "--realtime", "--precision", "f32"][..],
            "--realtime",
        ),
        (
            &["scenario", "stop", "--realtime", "--commands", "tcp://x"][..],
            "--commands",
        ),
        (
            &["scenario", "stop", "--realtime", "--commands", "udp://"][..],
            "--commands",
        ),
        (
            &[
                "scenario",
                "stop",
                "--realtime",
                "--commands",
                "udp://256.1.1.1:9",
            ][..],
            "--commands",
        ),
        (
            &["scenario", "stop", "--commands", "udp://127.0.0.1:0"][..],
            "--realtime",
        ),
    ] {
        let out = platoon_in(dir.path(), args, &[], Some(b""));
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(says), "{args:?}: {err}");
        assert_eq!(tree(dir.path()), before, "{args:?}");
    }
}

/// The live CLI, spawned with its stderr read line by line as it comes.
fn spawn_live(
    cwd: &std::path::Path,
    args: &[&str],
) -> (
    std::process::Child,
    std::sync::mpsc::Receiver<String>,
    std::thread::JoinHandle<()>,
) {
    let mut child = Command::new(env!("CARGO_BIN_EXE_platoon"))
        .current_dir(cwd)
        .args(args)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("the binary runs");
    let err = child.stderr.take().unwrap();
    let (tx, rx) = std::sync::mpsc::channel();
    let h = std::thread::spawn(move || {
        for line in BufReader::new(err).lines() {
            let Ok(line) = line else { break };
            if tx.send(line).is_err() {
                break;
            }
        }
    });
    (child, rx, h)
}

/// A class of bad command lines: each is refused (or warned about) as
/// `error: stdin:LINE: ...` in the command's own 1-based terms, at the
/// line it is on, and the run goes on to the offline stop.
#[test]
fn bad_commands_are_said_by_line_and_the_run_goes_on() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let off = platoon_in(
        d,
        &["-q", "scenario", "stop", "--no-plots", "--out", "off"],
        &[],
        None,
    );
    assert!(off.status.success());
    // (line, what the message on it says)
    let bad: &[(&str, &str)] = &[
        ("not json", "error: stdin:1: not a command"),
        (r#"{"cmd":"warp"}"#, "error: stdin:2: unknown cmd 'warp'"),
        (
            r#"{"cmd":"fault","vehicle":9,"wheel":1,"component":"U_m","magnitude":0.5}"#,
            "error: stdin:3: fault: \"vehicle\": 9 does not exist: 1 to 4 (1-based)",
        ),
        (
            r#"{"cmd":"fault","vehicle":0,"wheel":1,"component":"U_m","magnitude":0.5}"#,
            "error: stdin:4: fault: \"vehicle\": 0 does not exist: 1 to 4 (1-based)",
        ),
        (
            r#"{"cmd":"fault","vehicle":2,"wheel":9,"component":"U_m","magnitude":0.5}"#,
            "error: stdin:5: fault: \"wheel\": 9 does not exist: 1 to 4 (1-based)",
        ),
        (
            r#"{"cmd":"clear_fault","vehicle":5,"wheel":1}"#,
            "error: stdin:6: clear_fault: \"vehicle\": 5 does not exist",
        ),
        (
            r#"{"cmd":"fault","vehicle":1,"wheel":1,"component":"U_m","magnitude":2}"#,
            "error: stdin:7: fault: \"magnitude\": a U_m fault's magnitude must be in",
        ),
        (
            r#"{"cmd":"fault","vehicle":1,"wheel":1,"component":"U_m","mode":"stuck","magnitude":0.5}"#,
            "error: stdin:8: fault: \"mode\": 'stuck' is for a sensor",
        ),
        (
            r#"{"cmd":"fault","vehicle":1,"wheel":1,"component":"D_f:i","mode":"frozen","magnitude":0.5}"#,
            "error: stdin:9: fault: \"mode\": unknown 'frozen'",
        ),
        (
            r#"{"cmd":"voltage","value":"high"}"#,
            "error: stdin:10: not a command",
        ),
        (
            r#"{"cmd":"voltage","value":1000000}"#,
            "error: stdin:11: voltage: \"value\"",
        ),
        (r#"{"cmd":"stop","at":-3}"#, "error: stdin:12: stop: \"at\""),
        (
            r#"{"cmd":"voltage","value":0,"at":95}"#,
            "warning: stdin:13: voltage: \"at\": 95 s is not before the run's horizon 90 s",
        ),
        ("", ""),
        (
            r#"{"cmd":"fault","vehicle":1,"wheel":1,"component":"U_m"}"#,
            "error: stdin:15: fault: needs \"magnitude\"",
        ),
    ];
    let mut commands: Vec<u8> = Vec::new();
    for (line, _) in bad {
        commands.extend_from_slice(line.as_bytes());
        commands.push(b'\n');
    }
    commands.extend_from_slice(b"{\"cmd\":\"stop\",\"at\":55}\n");
    let args = [
        "-q",
        "scenario",
        "stop",
        "--realtime",
        "--speed",
        "2000",
        "--rate",
        "2",
        "--no-plots",
        "--out",
        "live",
    ];
    let live = platoon_in(d, &args, &[], Some(&commands));
    let err = String::from_utf8_lossy(&live.stderr);
    assert!(live.status.success(), "{err}");
    for (line, says) in bad {
        assert!(err.contains(says), "{line} => {says}\n{err}");
    }
    for l in err.lines() {
        assert!(
            l.starts_with("realtime: ")
                || ((l.starts_with("error: stdin:") || l.starts_with("warning: stdin:"))
                    && !l.contains("0-based")
                    && !l.contains("Fault {")),
            "{l}"
        );
    }
    assert_eq!(
        err.lines().filter(|l| l.contains("stdin:")).count(),
        bad.len() - 1,
        "{err}"
    );
    assert!(err.contains("realtime: 181 state lines"), "{err}");
    let a = std::fs::read(d.join("off/timeseries.csv")).unwrap();
    let b = std::fs::read(d.join("live/timeseries.csv")).unwrap();
    assert!(a == b, "the bad lines changed the run");
}

/// A command read after its "at": a warning naming its line, then applied.
#[test]
fn a_command_read_late_is_said_by_line() {
    let dir = tempfile::tempdir().unwrap();
    let args = [
        "scenario",
        "stop",
        "--realtime",
        "--speed",
        "10",
        "--rate",
        "1",
        "--duration",
        "10",
    ];
    let (mut child, rx, h) = spawn_live(dir.path(), &args);
    // the command goes in once the stream is past t = 2 s
    let mut stdout = BufReader::new(child.stdout.take().unwrap());
    let mut line = String::new();
    loop {
        line.clear();
        assert!(
            stdout.read_line(&mut line).unwrap() > 0,
            "the stream ended early"
        );
        let v: serde_json::Value = serde_json::from_str(&line).unwrap();
        if v["t"].as_f64().unwrap() >= 2.0 {
            break;
        }
    }
    let mut stdin = child.stdin.take().unwrap();
    stdin
        .write_all(b"\n{\"cmd\":\"clear_fault\",\"vehicle\":2,\"wheel\":3,\"at\":0.5}\n")
        .unwrap();
    drop(stdin);
    let mut rest = String::new();
    std::io::Read::read_to_string(&mut stdout, &mut rest).unwrap();
    let out = child.wait_with_output().unwrap();
    h.join().unwrap();
    let err: Vec<String> = rx.try_iter().collect();
    assert!(out.status.success(), "{err:?}");
    assert!(
        err.iter().any(|l| l
            .starts_with("warning: stdin:2: clear_fault: \"at\" 0.5 s read late: applied at t = ")),
        "{err:?}"
    );
    assert!(
        err.iter()
            .any(|l| l.starts_with("realtime: 11 state lines")),
        "{err:?}"
    );
}

/// `--commands udp://HOST:PORT`: the stop scenario driven over UDP (port 0:
/// the CLI binds a free one and says which) ends as the offline stop, to
/// the byte; bad datagrams are said as `error: udp:N`.
#[test]
fn stop_over_udp_is_the_offline_stop() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let off = platoon_in(
        d,
        &["-q", "scenario", "stop", "--no-plots", "--out", "off"],
        &[],
        None,
    );
    assert!(off.status.success());
    let args = [
        "-q",
        "scenario",
        "stop",
        "--realtime",
        "--speed",
        "20",
        "--rate",
        "2",
        "--commands",
        "udp://127.0.0.1:0",
        "--no-plots",
        "--out",
        "live",
    ];
    let (child, rx, h) = spawn_live(d, &args);
    let addr = loop {
        let said = rx
            .recv_timeout(Duration::from_secs(60))
            .expect("the CLI says its command port");
        if let Some(a) = said.strip_prefix("realtime: commands on udp://") {
            break a.to_string();
        }
    };
    let addr = addr.as_str();
    let sock = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
    sock.send_to(b"not json", addr).unwrap();
    sock.send_to(b"{\"cmd\":\"warp\"}\n{\"cmd\":\"stop\",\"at\":55}\n", addr)
        .unwrap();
    let out = child.wait_with_output().unwrap();
    h.join().unwrap();
    let err: Vec<String> = rx.try_iter().collect();
    assert!(out.status.success(), "{err:?}");
    assert!(
        err.iter()
            .any(|l| l.starts_with("error: udp:1: not a command")),
        "{err:?}"
    );
    assert!(
        err.iter()
            .any(|l| l.starts_with("error: udp:2: unknown cmd 'warp'")),
        "{err:?}"
    );
    assert!(!err.iter().any(|l| l.contains("read late")), "{err:?}");
    assert!(
        err.iter()
            .any(|l| l.starts_with("realtime: 181 state lines")),
        "{err:?}"
    );
    let a = std::fs::read(d.join("off/timeseries.csv")).unwrap();
    let b = std::fs::read(d.join("live/timeseries.csv")).unwrap();
    assert!(a == b, "the UDP-driven stop differs from the offline one");
}

/// `--stream udp://` to a port nobody listens on: the first send error is
/// said once on stderr, and the run goes on to its end.
#[test]
fn a_stream_send_error_is_said_once() {
    let dir = tempfile::tempdir().unwrap();
    let port = {
        let s = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
        s.local_addr().unwrap().port()
    };
    let stream = format!("udp://127.0.0.1:{port}");
    let args = [
        "scenario",
        "stop",
        "--realtime",
        "--speed",
        "200",
        "--rate",
        "10",
        "--duration",
        "10",
        "--stream",
        &stream,
    ];
    let out = platoon_in(dir.path(), &args, &[], Some(b""));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{err}");
    let said: Vec<&str> = err.lines().filter(|l| l.contains("--stream")).collect();
    assert_eq!(said.len(), 1, "{err}");
    assert!(said[0].starts_with(&format!(
        "warning: --stream {stream}: sending a state line failed"
    )));
    assert!(err.contains("realtime: 101 state lines"), "{err}");
}
