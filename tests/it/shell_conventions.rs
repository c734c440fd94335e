//! Shell conventions of the binary: completions, the man page, `-q`/`-v`,
//! `campaign run --json`, `campaign validate`, a campaign read from stdin
//! (`-`), the value lists of `--backend`, `--cpu-kernel`, `--precision`, and
//! a stderr free of messages from the GPU drivers the adapter probe loads.

use crate::common::*;
use std::path::Path;
use std::process::{Command, Output, Stdio};

/// A small valid campaign (a few runs of a few seconds).
const SMALL: &str = r#"[campaign]
name = "shell"
runs = 6
seed = 7
duration_s = 3.0
dt_s = 0.001
diag_period_s = 0.01
policies = ["paper", "none"]

[faults]
per_platoon = [1, 2]
onset_s = [0.5, 2.0]

[faults.components]
k = 1.0
U_m = 1.0
R_m = 1.0

[faults.magnitude]
k = [0.1, 0.5]
U_m = [0.1, 0.5]
R_m = [0.5, 2.0]

[fdi]
r1 = 1.0
r2 = 0.5
debounce = 1
"#;

fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}

fn assert_ok(o: &Output, what: &str) {
    assert_eq!(
        o.status.code(),
        Some(0),
        "{what}: stderr {}",
        text(&o.stderr)
    );
}

/// A temporary working folder holding `small.toml`.
/// The binary in `cwd` with `stdin` (nothing when `None`).
fn platoon_stdin(cwd: &Path, args: &[&str], stdin: Option<&[u8]>) -> Output {
    platoon_in(cwd, args, &[], stdin)
}

fn workdir() -> tempfile::TempDir {
    let d = tempfile::tempdir().unwrap();
    std::fs::write(d.path().join("small.toml"), SMALL).unwrap();
    d
}

#[test]
fn short_flags_for_the_output_folder_and_the_threads() {
    let d = workdir();
    let out = d.path().join("o");
    let o = platoon_stdin(
        d.path(),
        &[
            "campaign",
            "run",
            "small.toml",
            "-o",
            out.to_str().unwrap(),
            "-j",
            "1",
            "-q",
        ],
        None,
    );
    assert_ok(&o, "campaign run -o -j");
    assert!(out.join("summary.json").is_file());
    // -j is --threads: its range check holds
    let o = platoon_stdin(
        d.path(),
        &["campaign", "validate", "small.toml", "-j", "0"],
        None,
    );
    assert_eq!(o.status.code(), Some(2), "{}", text(&o.stderr));
    assert!(text(&o.stderr).contains("1 to 1024"), "{}", text(&o.stderr));
}

#[test]
fn completions_for_every_shell_name_the_subcommands() {
    for shell in ["bash", "zsh", "fish", "powershell", "elvish"] {
        let o = platoon(&["completions", shell]);
        assert_ok(&o, shell);
        let s = text(&o.stdout);
        assert!(!s.trim().is_empty(), "{shell}: empty script");
        for sub in [
            "scenario",
            "campaign",
            "validate",
            "merge",
            "fsm",
            "bench",
            "devices",
            "completions",
        ] {
            assert!(s.contains(sub), "{shell}: no {sub} in the script");
        }
        // the flags too, and (where the shell's script lists them) the values
        assert!(s.contains("cpu-kernel"), "{shell}");
        if ["bash", "zsh", "fish"].contains(&shell) {
            assert!(s.contains("avx512") && s.contains("baseline"), "{shell}");
        }
        // `scenario <TAB>` offers the scenario names (clap's fish script
        // completes no positional values)
        if ["bash", "zsh"].contains(&shell) {
            assert!(s.contains("reconfigured"), "{shell}: no scenario names");
        }
        assert!(o.stderr.is_empty(), "{shell}: {}", text(&o.stderr));
    }
    let o = platoon(&["completions", "tcsh"]);
    assert_eq!(o.status.code(), Some(2));
    let e = text(&o.stderr);
    assert!(e.contains("'tcsh'") && e.contains("bash"), "{e}");
}

/// Roff-ish: the first request after the string definitions (`.ie`/`.el`)
/// is `title` (`.TH NAME SECTION ...`), then the sections; no line of
/// clap's plain help text leaks in.
fn assert_roff(s: &str, title: &str) {
    let mut lines = s
        .lines()
        .skip_while(|l| l.starts_with(".ie ") || l.starts_with(".el "));
    let th = lines.next().unwrap_or_default();
    assert!(
        th.starts_with(title),
        "{title}: first request {th:?} in\n{s}"
    );
    assert!(s.contains("\n.SH NAME\n"), "{title}: no NAME section");
    assert!(!s.contains("Usage: "), "{title}: plain help text");
}

#[test]
fn the_man_page_is_roff_for_the_command_and_its_subcommands() {
    let o = platoon(&["man"]);
    assert_ok(&o, "man");
    let s = text(&o.stdout);
    assert_roff(&s, ".TH platoon 1");
    for needle in [
        ".SH NAME",
        ".SH SYNOPSIS",
        "campaign",
        "\\-\\-quiet",
        ".SH \"EXIT STATUS\"",
        ".SH ENVIRONMENT",
        "WGPU_ADAPTER_NAME",
        ".SH EXAMPLES",
    ] {
        assert!(s.contains(needle), "no {needle:?} in the man page");
    }
    for (args, title, flag) in [
        (&["man", "campaign"][..], ".TH platoon-campaign", "validate"),
        (
            &["man", "campaign", "run"][..],
            ".TH platoon-campaign-run",
            "\\-\\-json",
        ),
        (
            &["man", "campaign", "validate"][..],
            ".TH platoon-campaign-validate",
            "\\-\\-calibrate\\-s",
        ),
        (&["man", "scenario"][..], ".TH platoon-scenario", "f32"),
    ] {
        let o = platoon(args);
        assert_ok(&o, &format!("{args:?}"));
        let s = text(&o.stdout);
        assert_roff(&s, title);
        assert!(s.contains(flag), "{args:?}: no {flag:?}");
    }
    for (args, says) in [
        (&["man", "nosuch"][..], "\"nosuch\""),
        (&["man", "campaign", "walk"][..], "\"walk\""),
        (&["man", "fsm", "x"][..], "no subcommand"),
    ] {
        let o = platoon(args);
        assert_eq!(o.status.code(), Some(2), "{args:?}");
        let e = text(&o.stderr);
        assert!(e.contains(says), "{args:?}: {e}");
        assert!(o.stdout.is_empty(), "{args:?}");
    }
}

#[test]
fn quiet_is_silent_on_stderr_and_verbose_says_more() {
    let d = workdir();
    let run = |flag: Option<&str>, out: &str| {
        let mut args: Vec<&str> = flag.into_iter().collect();
        args.extend([
            "campaign",
            "run",
            "small.toml",
            "--backend",
            "cpu",
            "--out",
            out,
        ]);
        platoon_stdin(d.path(), &args, None)
    };
    let normal = run(None, "normal");
    assert_ok(&normal, "normal");
    let normal_err = text(&normal.stderr);
    assert!(
        normal_err.contains("campaign shell: runs 0..6"),
        "{normal_err}"
    );
    for q in ["-q", "--quiet"] {
        let o = run(Some(q), &format!("out{q}"));
        assert_ok(&o, q);
        assert!(o.stderr.is_empty(), "{q}: stderr {}", text(&o.stderr));
        // the results still go to stdout and the folder
        assert!(text(&o.stdout).contains("results in"), "{q}");
        assert_eq!(
            std::fs::read(d.path().join(format!("out{q}/runs.csv"))).unwrap(),
            std::fs::read(d.path().join("normal/runs.csv")).unwrap()
        );
    }
    for v in ["-v", "--verbose"] {
        let o = run(Some(v), &format!("out{v}"));
        assert_ok(&o, v);
        let e = text(&o.stderr);
        for needle in [
            "backend: cpu",
            "chunk: ",
            "timing: ",
            "SHA-256",
            "staging in",
        ] {
            assert!(e.contains(needle), "{v}: no {needle:?} in {e}");
        }
        assert!(e.len() > normal_err.len(), "{v}");
    }
    // errors are printed under -q; -q and -v together are bad usage
    let o = platoon_stdin(d.path(), &["-q", "campaign", "run", "missing.toml"], None);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        text(&o.stderr).contains("missing.toml:1:1"),
        "{}",
        text(&o.stderr)
    );
    let o = platoon_stdin(
        d.path(),
        &["-q", "-v", "campaign", "validate", "small.toml"],
        None,
    );
    assert_eq!(o.status.code(), Some(2));
    assert!(text(&o.stderr).contains("--verbose"), "{}", text(&o.stderr));
    // global: accepted after the subcommand too; scenario and bench are quiet too
    let o = platoon_stdin(
        d.path(),
        &[
            "scenario",
            "normal",
            "--duration",
            "1",
            "--no-plots",
            "--out",
            "sc",
            "-q",
        ],
        None,
    );
    assert_ok(&o, "scenario -q");
    assert!(o.stderr.is_empty(), "{}", text(&o.stderr));
    let o = platoon_stdin(
        d.path(),
        &[
            "bench",
            "--backend",
            "cpu",
            "--platoons",
            "16",
            "--duration",
            "0.01",
            "--repeat",
            "1",
            "--quiet",
        ],
        None,
    );
    assert_ok(&o, "bench -q");
    assert!(o.stderr.is_empty(), "{}", text(&o.stderr));
}

#[test]
fn json_prints_the_summary_and_nothing_else_on_stdout() {
    let d = workdir();
    let o = platoon_stdin(
        d.path(),
        &[
            "campaign",
            "run",
            "small.toml",
            "--backend",
            "cpu",
            "--out",
            "j",
            "--json",
        ],
        None,
    );
    assert_ok(&o, "--json");
    let stdout: serde_json::Value =
        serde_json::from_slice(&o.stdout).expect("stdout is one JSON document");
    let file: serde_json::Value =
        serde_json::from_slice(&std::fs::read(d.path().join("j/summary.json")).unwrap()).unwrap();
    assert_eq!(stdout, file);
    assert!(stdout.get("policies").is_some(), "{stdout}");
    let e = text(&o.stderr);
    assert!(
        e.contains("progress: 6/6 runs") && e.contains("results in"),
        "{e}"
    );
    // a finished folder resumed: the same summary again
    let o = platoon_stdin(
        d.path(),
        &[
            "campaign",
            "run",
            "small.toml",
            "--backend",
            "cpu",
            "--out",
            "j",
            "--json",
            "--resume",
        ],
        None,
    );
    assert_ok(&o, "--json --resume");
    let again: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(again, file);
    assert!(text(&o.stderr).contains("already complete"));
    // with -q, stderr is empty and stdout still the summary
    let o = platoon_stdin(
        d.path(),
        &[
            "-q",
            "campaign",
            "run",
            "small.toml",
            "--backend",
            "cpu",
            "--out",
            "k",
            "--json",
        ],
        None,
    );
    assert_ok(&o, "-q --json");
    assert!(o.stderr.is_empty(), "{}", text(&o.stderr));
    let k: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let kf: serde_json::Value =
        serde_json::from_slice(&std::fs::read(d.path().join("k/summary.json")).unwrap()).unwrap();
    assert_eq!(k, kf);
}

#[test]
fn validate_reports_the_work_and_writes_nothing() {
    let d = workdir();
    let before = tree(d.path());
    let o = platoon_stdin(
        d.path(),
        &[
            "campaign",
            "validate",
            "small.toml",
            "--backend",
            "cpu",
            "--calibrate-s",
            "0.01",
        ],
        None,
    );
    assert_ok(&o, "validate");
    let s = text(&o.stdout);
    for needle in [
        "campaign shell (small.toml): valid",
        "runs     6, seed 7",
        "policies 2 (paper, none)",
        // runs x (policies + 1)
        "lanes    18 (6 runs x (2 policies + the fault-free reference))",
        "steps    3000 per lane",
        "5.400e4 platoon-steps",
        "estimate ",
        "measured on this machine by running the first 18 lanes of this campaign",
    ] {
        assert!(s.contains(needle), "no {needle:?} in:\n{s}");
    }
    assert_eq!(tree(d.path()), before, "validate wrote something");
    // the overrides and the shard as run takes them
    let o = platoon_stdin(
        d.path(),
        &[
            "campaign",
            "validate",
            "small.toml",
            "--runs",
            "10",
            "--seed",
            "3",
            "--shard",
            "2/2",
            "--backend",
            "cpu",
            "--calibrate-s",
            "0.01",
        ],
        None,
    );
    assert_ok(&o, "validate --shard");
    let s = text(&o.stdout);
    assert!(
        s.contains("runs     5 (shard 2/2: runs 5..10 of 10), seed 3"),
        "{s}"
    );
    assert!(s.contains("lanes    15 (5 runs"), "{s}");
    assert_eq!(tree(d.path()), before, "validate wrote something");
    // the calibration's length is a range: outside it, refused naming the flag
    for bad in ["0", "-1", "0.001", "60.5", "1e9", "abc", "nan", "inf", ""] {
        let o = platoon_stdin(
            d.path(),
            &["campaign", "validate", "small.toml", "--calibrate-s", bad],
            None,
        );
        let e = text(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "--calibrate-s {bad:?}: {e}");
        assert!(e.contains("'--calibrate-s <CALIBRATE_S>'"), "{bad:?}: {e}");
        assert!(o.stdout.is_empty(), "{bad:?}");
    }
    for ok in ["0.01", "60"] {
        // accepted (checked before the calibration: --runs over the limit stops it)
        let o = platoon_stdin(
            d.path(),
            &[
                "campaign",
                "validate",
                "small.toml",
                "--calibrate-s",
                ok,
                "--runs",
                "20000000",
            ],
            None,
        );
        let e = text(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{ok}: {e}");
        assert!(
            e.contains("--runs 20000000: ") && e.contains("--allow-huge"),
            "{ok}: {e}"
        );
    }
    assert_eq!(tree(d.path()), before, "validate wrote something");
    // from stdin, with the same report
    let o = platoon_stdin(
        d.path(),
        &[
            "campaign",
            "validate",
            "-",
            "--backend",
            "cpu",
            "--calibrate-s",
            "0.01",
        ],
        Some(SMALL.as_bytes()),
    );
    assert_ok(&o, "validate -");
    assert!(text(&o.stdout).contains("campaign shell (<stdin>): valid"));
    assert_eq!(tree(d.path()), before, "validate - wrote something");
}

/// A bad campaign: edits of [`SMALL`], the piece of the edited text that the
/// error points at (`|` marks the column), a phrase of the message.
type BadCase = (
    &'static [(&'static str, &'static str)],
    &'static str,
    &'static str,
);

const BAD: &[BadCase] = &[
    (&[("runs = 6", "runs = 0")], "runs = |0", "runs"),
    (&[("runs = 6", "runs = -6")], "runs = |-6", "runs"),
    (
        &[("seed = 7", "seed = \"x\"")],
        "seed = |\"x\"",
        "expected u64",
    ),
    (&[("dt_s = 0.001", "dt_s = 0.005")], "dt_s = |0.005", "dt_s"),
    (&[("dt_s = 0.001", "dt_s = 0")], "dt_s = |0", "dt_s"),
    (
        &[("duration_s = 3.0", "duration_s = -3.0")],
        "duration_s = |-3.0",
        "duration",
    ),
    (
        &[("\"paper\", \"none\"", "\"paper\", \"teleport\"")],
        "\"paper\", |\"teleport\"",
        "teleport",
    ),
    (
        &[("onset_s = [0.5, 2.0]", "onset_s = [0.5, 9.0]")],
        "onset_s = |[0.5, 9.0]",
        "horizon",
    ),
    (
        &[("debounce = 1", "debounce = 0")],
        "debounce = |0",
        "at least 1",
    ),
    (&[("r2 = 0.5", "r2 = 0")], "r2 = |0", "fdi.r2"),
    (
        &[("k = [0.1, 0.5]", "k = [0.1, 0.2, 0.3]")],
        "k = |[0.1, 0.2, 0.3]",
        "exactly two",
    ),
    (
        &[("runs = 6", "runs = 1000000000000")],
        "runs = |1000000000000",
        "--allow-huge",
    ),
    (&[("[fdi]", "[fdi")], "[fdi|", "unclosed table"),
    (&[("name = \"shell\"\n", "")], "|[campaign]", "name"),
];

/// `line:col` of the `|` in `marked` within `text`.
fn line_col(text: &str, marked: &str) -> String {
    let bar = marked.find('|').unwrap();
    let plain = marked.replacen('|', "", 1);
    let at = text
        .find(&plain)
        .unwrap_or_else(|| panic!("{plain:?} not in the file"))
        + bar;
    let (l, c) = platoon::campaign::spec::line_col(text, at);
    format!("{l}:{c}")
}

#[test]
fn validate_refuses_bad_files_located_as_run_does_and_writes_nothing() {
    for (i, (edits, at, says)) in BAD.iter().enumerate() {
        let mut t = SMALL.to_string();
        for (old, new) in *edits {
            assert!(t.contains(old), "case {i}: no {old:?}");
            t = t.replacen(old, new, 1);
        }
        let loc = line_col(&t, at);
        let d = tempfile::tempdir().unwrap();
        std::fs::write(d.path().join("bad.toml"), &t).unwrap();
        let before = tree(d.path());
        let mut messages = Vec::new();
        for (cmd, file) in [
            ("validate", "bad.toml"),
            ("validate", "-"),
            ("run", "bad.toml"),
            ("run", "-"),
        ] {
            let o = platoon_stdin(
                d.path(),
                &["campaign", cmd, file, "--backend", "cpu"],
                Some(t.as_bytes()),
            );
            let e = text(&o.stderr);
            assert_eq!(o.status.code(), Some(2), "case {i} {cmd} {file}: {e}");
            let name = if file == "-" { "<stdin>" } else { file };
            let prefix = format!("error: {name}:{loc}: ");
            assert!(
                e.starts_with(&prefix),
                "case {i} {cmd} {file}: want {prefix:?}, got {e}"
            );
            assert!(
                e.contains(says),
                "case {i} {cmd} {file}: no {says:?} in {e}"
            );
            assert!(
                o.stdout.is_empty(),
                "case {i} {cmd} {file}: {}",
                text(&o.stdout)
            );
            assert_eq!(
                tree(d.path()),
                before,
                "case {i} {cmd} {file} wrote something"
            );
            messages.push(e.replacen(name, "SOURCE", 1));
        }
        // one message for the four ways in
        assert!(
            messages.windows(2).all(|w| w[0] == w[1]),
            "case {i}: {messages:#?}"
        );
    }
    // not UTF-8, an unreadable path, on both commands
    let d = tempfile::tempdir().unwrap();
    std::fs::write(d.path().join("bin.toml"), b"[campaign]\nname = \"\xff\"\n").unwrap();
    let before = tree(d.path());
    for cmd in ["validate", "run"] {
        for (file, stdin, says) in [
            ("bin.toml", None, "bin.toml:1:1: not UTF-8"),
            ("-", Some(&b"\xfe\xff"[..]), "<stdin>:1:1: not UTF-8"),
            ("missing.toml", None, "missing.toml:1:1: cannot read"),
            (".", None, ".:1:1: cannot read"),
        ] {
            let o = platoon_stdin(d.path(), &["campaign", cmd, file], stdin);
            assert_eq!(o.status.code(), Some(2), "{cmd} {file}");
            assert!(
                text(&o.stderr).contains(says),
                "{cmd} {file}: {}",
                text(&o.stderr)
            );
            assert_eq!(tree(d.path()), before);
        }
    }
}

#[test]
fn a_campaign_from_stdin_gives_the_file_campaigns_results_and_resumes() {
    let d = workdir();
    let o = platoon_stdin(
        d.path(),
        &[
            "campaign",
            "run",
            "small.toml",
            "--backend",
            "cpu",
            "--out",
            "file",
        ],
        None,
    );
    assert_ok(&o, "file");
    let o = platoon_stdin(
        d.path(),
        &["campaign", "run", "-", "--backend", "cpu", "--out", "stdin"],
        Some(SMALL.as_bytes()),
    );
    assert_ok(&o, "stdin");
    for f in ["runs.csv", "faults.csv", "campaign.toml"] {
        assert_eq!(
            std::fs::read(d.path().join("stdin").join(f)).unwrap(),
            std::fs::read(d.path().join("file").join(f)).unwrap(),
            "{f} differs"
        );
    }
    // the stored copy is the text read from stdin
    assert_eq!(
        std::fs::read(d.path().join("stdin/campaign.toml")).unwrap(),
        SMALL.as_bytes()
    );
    // the campaign's identity is its text, wherever it was read from
    let m = |dir: &str| -> serde_json::Value {
        serde_json::from_slice(&std::fs::read(d.path().join(dir).join("manifest.json")).unwrap())
            .unwrap()
    };
    assert_eq!(m("stdin")["campaign_sha256"], m("file")["campaign_sha256"]);
    // a finished stdin result resumes (as complete) from the same text on
    // stdin or in a file, and refuses another text
    for (file, stdin) in [("-", Some(SMALL.as_bytes())), ("small.toml", None)] {
        let o = platoon_stdin(
            d.path(),
            &[
                "campaign",
                "run",
                file,
                "--backend",
                "cpu",
                "--out",
                "stdin",
                "--resume",
            ],
            stdin,
        );
        assert_ok(&o, "resume");
        assert!(
            text(&o.stdout).contains("already complete"),
            "{}",
            text(&o.stdout)
        );
    }
    let other = SMALL.replace("seed = 7", "seed = 8");
    let o = platoon_stdin(
        d.path(),
        &[
            "campaign",
            "run",
            "-",
            "--backend",
            "cpu",
            "--out",
            "stdin",
            "--resume",
        ],
        Some(other.as_bytes()),
    );
    assert_eq!(o.status.code(), Some(2), "{}", text(&o.stderr));
    // shards from stdin and from the file merge into the unsharded result
    for (k, file, stdin) in [
        ("1/2", "-", Some(SMALL.as_bytes())),
        ("2/2", "small.toml", None),
    ] {
        let out = format!("s{}", &k[..1]);
        let o = platoon_stdin(
            d.path(),
            &[
                "campaign",
                "run",
                file,
                "--backend",
                "cpu",
                "--shard",
                k,
                "--out",
                &out,
            ],
            stdin,
        );
        assert_ok(&o, k);
    }
    let o = platoon_stdin(
        d.path(),
        &["campaign", "merge", "s1", "s2", "--out", "merged"],
        None,
    );
    assert_ok(&o, "merge");
    assert_eq!(
        std::fs::read(d.path().join("merged/runs.csv")).unwrap(),
        std::fs::read(d.path().join("file/runs.csv")).unwrap()
    );
}

#[test]
fn value_lists_refuse_other_values_and_keep_their_names() {
    let d = workdir();
    let cases: &[(&[&str], &str, &[&str])] = &[
        (
            &["campaign", "run", "small.toml", "--out", "o"],
            "--backend",
            &["auto", "gpu", "cpu"],
        ),
        (
            &["campaign", "run", "small.toml", "--out", "o"],
            "--cpu-kernel",
            &["auto", "avx512", "avx2", "baseline", "scalar"],
        ),
        (
            &["campaign", "validate", "small.toml"],
            "--backend",
            &["auto", "gpu", "cpu"],
        ),
        (
            &["campaign", "validate", "small.toml"],
            "--cpu-kernel",
            &["auto", "avx512", "avx2", "baseline", "scalar"],
        ),
        (&["bench"], "--backend", &["all", "cpu", "gpu"]),
        (
            &["bench"],
            "--cpu-kernel",
            &["auto", "avx512", "avx2", "baseline", "scalar"],
        ),
        (
            &["scenario", "normal", "--out", "o"],
            "--precision",
            &["f32", "f64"],
        ),
    ];
    let before = tree(d.path());
    for (args, flag, values) in cases {
        // near misses: case, spacing, a value of another flag, empty
        for bad in ["CPU", "Auto", " cpu", "avx9", "f16", "sse2", "all2", ""] {
            if values.contains(&bad) {
                continue;
            }
            let mut a = args.to_vec();
            a.extend([*flag, bad]);
            let o = platoon_stdin(d.path(), &a, None);
            let e = text(&o.stderr);
            assert_eq!(o.status.code(), Some(2), "{a:?}: {e}");
            let says = if bad.is_empty() {
                format!("a value is required for '{flag} <")
            } else {
                format!("invalid value '{bad}' for '{flag} <")
            };
            assert!(e.contains(&says), "{a:?}: {e}");
            let list = format!("[possible values: {}]", values.join(", "));
            assert!(e.contains(&list), "{a:?}: no {list:?} in {e}");
            assert_eq!(tree(d.path()), before, "{a:?} wrote something");
        }
        // --help lists every value
        let mut a = args[..args
            .iter()
            .position(|x| x.ends_with(".toml") || *x == "normal")
            .unwrap_or(args.len())]
            .to_vec();
        a.push("--help");
        let o = platoon_stdin(d.path(), &a, None);
        assert_ok(&o, &format!("{a:?}"));
        let h = text(&o.stdout);
        for v in *values {
            assert!(h.contains(&format!("- {v}:")), "{a:?}: no {v} in the help");
        }
    }
    // every CPU kernel name is accepted: it runs, or this CPU lacks it and
    // the refusal names the flag
    for k in ["auto", "avx512", "avx2", "baseline", "scalar"] {
        let o = platoon_stdin(
            d.path(),
            &[
                "campaign",
                "validate",
                "small.toml",
                "--backend",
                "cpu",
                "--cpu-kernel",
                k,
                "--calibrate-s",
                "0.01",
            ],
            None,
        );
        match o.status.code() {
            Some(0) => assert!(text(&o.stdout).contains("estimate "), "{k}"),
            Some(2) => {
                let e = text(&o.stderr);
                assert!(
                    e.contains(&format!("--cpu-kernel {k}: this CPU cannot run")),
                    "{k}: {e}"
                );
            }
            c => panic!("{k}: exit {c:?}: {}", text(&o.stderr)),
        }
    }
    // the default precision and the other one both run
    for p in ["f32", "f64"] {
        let out = format!("sc-{p}");
        let o = platoon_stdin(
            d.path(),
            &[
                "scenario",
                "normal",
                "--duration",
                "1",
                "--no-plots",
                "--precision",
                p,
                "--out",
                &out,
            ],
            None,
        );
        assert_ok(&o, p);
        assert!(
            text(&o.stderr).contains(&format!("1 s, dt 0.001 s, {p}")),
            "{}",
            text(&o.stderr)
        );
    }
}

#[cfg(unix)]
#[test]
fn a_closed_stdout_ends_the_process_by_sigpipe_not_a_panic() {
    use std::os::unix::process::ExitStatusExt;
    let d = workdir();
    let mut child = Command::new(env!("CARGO_BIN_EXE_platoon"))
        .current_dir(d.path())
        .args([
            "campaign",
            "run",
            "small.toml",
            "--backend",
            "cpu",
            "--out",
            "o",
            "--json",
        ])
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // the reader goes away before the campaign has run: the summary's write fails
    drop(child.stdout.take());
    let o = child.wait_with_output().unwrap();
    let e = text(&o.stderr);
    assert_eq!(o.status.signal(), Some(13), "{:?}: {e}", o.status);
    assert!(!e.contains("panicked"), "{e}");
    // the results were committed before the summary was printed
    assert!(d.path().join("o/manifest.json").is_file());
}

/// Issue 24 item 5a: the README's main job (`--backend auto`) probed the
/// adapters, and with Mesa's drivers (22.3: the implicit device-select
/// Vulkan layer asks the Wayland compositor for the display's GPU) and no
/// `XDG_RUNTIME_DIR` (a root shell, a container, a batch job),
/// libwayland-client printed `error: XDG_RUNTIME_DIR is invalid or not set
/// in the environment.` twice on stderr, then the job went on on the CPU.
/// Probing must not print what the user did not cause. (On a machine
/// without those drivers this passes either way; .ci/run installs them.)
#[test]
fn adapter_probing_prints_no_driver_errors_without_xdg_runtime_dir() {
    let d = tempfile::tempdir().unwrap();
    let quick = Path::new(env!("CARGO_MANIFEST_DIR")).join("campaigns/quick.toml");
    let quick = quick.to_str().unwrap();
    // the main job, on fewer runs (the probe is the same), and `devices`
    for args in [
        &["campaign", "run", quick, "--runs", "2", "--out", "out"][..],
        &["devices"][..],
    ] {
        let o = Command::new(env!("CARGO_BIN_EXE_platoon"))
            .current_dir(d.path())
            .args(args)
            .env_remove("XDG_RUNTIME_DIR")
            .stdin(Stdio::null())
            .output()
            .expect("the binary runs");
        assert_ok(&o, &args.join(" "));
        let err = text(&o.stderr);
        for line in err.lines() {
            assert!(
                !line.contains("XDG_RUNTIME_DIR") && !line.starts_with("error"),
                "{}: a line on stderr that platoon did not write: {line:?}\n{err}",
                args.join(" ")
            );
        }
    }
}
