//! `platoon scenario NAME --realtime` (issue 18): the stop scenario driven
//! through the command channel (stdin), at a high --speed, ends in the
//! offline `stop`'s state to the bit (the command says when it acts).

use crate::common::{platoon_in, tree};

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
        err.contains("realtime: ") && err.contains("lateness mean"),
        "{err}"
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
    ] {
        let out = platoon_in(dir.path(), args, &[], Some(b""));
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(says), "{args:?}: {err}");
        assert_eq!(tree(dir.path()), before, "{args:?}");
    }
}
