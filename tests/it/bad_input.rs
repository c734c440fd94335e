//! Bad input is refused (exit code 2), located (the flag, or file:line:col)
//! and writes nothing: each class of the bad-input corpus as a table of
//! cases run through the binary in an empty working folder, property loops
//! over the ranges through the library, and cases at the limits themselves
//! that are still accepted, so that nothing here passes by refusing all.

use crate::common::*;
use platoon::campaign::spec::{CampaignSpec, MAX_RUNS_PER_PROCESS};
use platoon::faults::{Component, MAX_RELATIVE_MAGNITUDE, MAX_SENSOR_BIAS, MAX_TAU};
use platoon::sim::scenario::{horizon_steps, MAX_STEPS, MAX_TIMESERIES_BYTES};
use platoon::sim::{ScenarioName, ScenarioSpec};
use platoon::Error;
use std::path::Path;
use std::process::Output;

/// A small valid campaign; every file case below edits it.
const GOOD: &str = r#"[campaign]
name = "bad-input"
runs = 4
seed = 1
duration_s = 5.0
dt_s = 0.001
diag_period_s = 0.01
policies = ["paper", "none"]

[faults]
per_platoon = [1, 2]
onset_s = [1.0, 2.0]
distinct_wheels = false

[faults.components]
k = 1.0
U_m = 1.0
R_m = 1.0
"D_f:i" = 1.0

[faults.magnitude]
k = [0.1, 0.5]
U_m = [0.1, 0.5]
R_m = [0.1, 0.5]
"D_f:i" = [0.1, 0.5]

[fdi]
r1 = 1.0
r2 = 0.5
debounce = 1

[mission]
min_progress = 0.75
nominal_progress = 0.99
"#;

/// Runs `args` in a temporary folder holding `files`; asserts exit code 2,
/// every needle in stderr, and the folder's tree byte for byte unchanged
/// (no `results/`, no staging folder, no touched input).
/// The binary in `cwd` with `env` added.
fn platoon_env(cwd: &Path, args: &[&str], env: &[(&str, &str)]) -> Output {
    platoon_in(cwd, args, env, None)
}

fn assert_refused(
    what: &str,
    files: &[(&str, &str)],
    args: &[&str],
    env: &[(&str, &str)],
    needles: &[&str],
) {
    let dir = tempfile::tempdir().unwrap();
    for (name, text) in files {
        std::fs::write(dir.path().join(name), text).unwrap();
    }
    let before = tree(dir.path());
    let o = platoon_env(dir.path(), args, env);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(
        o.status.code(),
        Some(2),
        "{what}: {args:?}: stderr {stderr}"
    );
    for n in needles {
        assert!(
            stderr.contains(n),
            "{what}: {args:?}: no {n:?} in: {stderr}"
        );
    }
    assert!(!stderr.contains("panicked"), "{what}: {stderr}");
    assert_eq!(
        tree(dir.path()),
        before,
        "{what}: {args:?} changed the tree"
    );
}

/// `text` with each `(old, new)` replaced once (`old` must be there).
fn edit(text: &str, edits: &[(&str, &str)]) -> String {
    let mut t = text.to_string();
    for (old, new) in edits {
        assert!(t.contains(old), "no {old:?} to edit");
        t = t.replacen(old, new, 1);
    }
    t
}

/// `file:line:col` of the first `|` in `marked` (a piece of `text` with a
/// `|` where the error must point).
fn location(file: &str, text: &str, marked: &str) -> String {
    let bar = marked.find('|').expect("a | marks the column");
    let plain = marked.replacen('|', "", 1);
    let at = text
        .find(&plain)
        .unwrap_or_else(|| panic!("{plain:?} not in the file"))
        + bar;
    let (line, col) = platoon::campaign::spec::line_col(text, at);
    format!("{file}:{line}:{col}: ")
}

/// One bad campaign file: the edits of `GOOD`, where the error points
/// (`|` in a piece of the edited file), and a phrase of the message.
struct FileCase {
    edits: &'static [(&'static str, &'static str)],
    at: &'static str,
    says: &'static str,
}

const fn case(
    edits: &'static [(&'static str, &'static str)],
    at: &'static str,
    says: &'static str,
) -> FileCase {
    FileCase { edits, at, says }
}

const FILE_CASES: &[FileCase] = &[
    // physically meaningless magnitudes: a negative voltage, gain or resistance
    case(
        &[("U_m = [0.1, 0.5]", "U_m = [0.1, 1.5]")],
        "U_m = |[0.1, 1.5]",
        "U_m",
    ),
    case(
        &[("k = [0.1, 0.5]", "k = [0.5, 1.01]")],
        "k = |[0.5, 1.01]",
        "k (1 - d)",
    ),
    case(
        &[("R_m = [0.1, 0.5]", "R_m = [-1.5, 0.5]")],
        "R_m = |[-1.5",
        "R_m (1 + d)",
    ),
    case(
        &[("R_m = [0.1, 0.5]", "R_m = [-1, 0.5]")],
        "R_m = |[-1,",
        "positive",
    ),
    // astronomically large magnitudes
    case(
        &[("R_m = [0.1, 0.5]", "R_m = [0.1, 1e300]")],
        "R_m = |[0.1, 1e300]",
        "must lie in",
    ),
    case(
        &[("\"D_f:i\" = [0.1, 0.5]", "\"D_f:i\" = [0.1, 1e300]")],
        "\"D_f:i\" = |[0.1, 1e300]",
        "bias",
    ),
    // negative onsets, onsets after the horizon
    case(
        &[("onset_s = [1.0, 2.0]", "onset_s = [-1.0, 2.0]")],
        "onset_s = |[-1.0",
        "onset",
    ),
    case(
        &[("onset_s = [1.0, 2.0]", "onset_s = [1.0, 6.0]")],
        "onset_s = |[1.0, 6.0]",
        "horizon",
    ),
    // negative progress thresholds
    case(
        &[("min_progress = 0.75", "min_progress = -0.1")],
        "min_progress = |-0.1",
        "non-negative",
    ),
    case(
        &[("nominal_progress = 0.99", "nominal_progress = -1")],
        "nominal_progress = |-1",
        "non-negative",
    ),
    case(
        &[("min_progress = 0.75", "min_progress = 1.5")],
        "min_progress = |1.5",
        "must not exceed",
    ),
    // debounce 0, a debounce longer than the horizon, thresholds that never fire
    case(
        &[("debounce = 1", "debounce = 0")],
        "debounce = |0",
        "at least 1",
    ),
    case(
        &[("debounce = 1", "debounce = 501")],
        "debounce = |501",
        "500 diagnosis samples",
    ),
    case(&[("r1 = 1.0", "r1 = inf")], "r1 = |inf", "fdi.r1"),
    case(&[("r2 = 0.5", "r2 = 0")], "r2 = |0", "fdi.r2"),
    // pairs given three (or one) elements
    case(
        &[("per_platoon = [1, 2]", "per_platoon = [1, 1, 1]")],
        "per_platoon = |[1, 1, 1]",
        "exactly two",
    ),
    case(
        &[("onset_s = [1.0, 2.0]", "onset_s = [1.0, 2.0, 3.0]")],
        "onset_s = |[1.0",
        "exactly two",
    ),
    case(
        &[("k = [0.1, 0.5]", "k = [0.1, 0.2, 0.3]")],
        "k = |[0.1, 0.2, 0.3]",
        "exactly two",
    ),
    case(
        &[("k = [0.1, 0.5]", "k = [0.1]")],
        "k = |[0.1]",
        "exactly two",
    ),
    case(
        &[("[fdi]", "[lead]\nprofile = [[0, 60, 1]]\n\n[fdi]")],
        "profile = [|[0, 60, 1]]",
        "exactly two",
    ),
    case(
        &[
            ("[fdi]", "[faults.profiles]\nintermittent = 1\n\n[fdi]"),
            (
                "distinct_wheels = false",
                "intermittent_duty = [0.1, 0.2, 0.3]",
            ),
        ],
        "intermittent_duty = |[0.1",
        "exactly two",
    ),
    case(
        &[("[fdi]", "[lead]\nprofile = [[0, 1e300]]\n\n[fdi]")],
        "profile = [|[0, 1e300]]",
        "voltage",
    ),
    // sensor noise: negative, astronomical
    case(
        &[("[fdi]", "[noise]\ncurrent_std_a = 1e300\n\n[fdi]")],
        "current_std_a = |1e300",
        "largest sensor noise",
    ),
    case(
        &[("[fdi]", "[noise]\nspeed_std_rad_s = -0.1\n\n[fdi]")],
        "speed_std_rad_s = |-0.1",
        "non-negative",
    ),
    // horizons: not whole steps, beyond any practical step count
    case(
        &[("duration_s = 5.0", "duration_s = 5.0005")],
        "duration_s = |5.0005",
        "whole number of steps",
    ),
    case(
        &[("duration_s = 5.0", "duration_s = 1e30")],
        "duration_s = |1e30",
        "limit of 10000000 steps",
    ),
    case(
        &[("dt_s = 0.001", "dt_s = 1e-320")],
        "duration_s = |5.0",
        "limit of 10000000 steps",
    ),
    case(
        &[("diag_period_s = 0.01", "diag_period_s = 0.0105")],
        "diag_period_s = |0.0105",
        "whole number",
    ),
    // a residual window longer than the horizon
    case(
        &[("diag_period_s = 0.01", "diag_period_s = 6.0")],
        "diag_period_s = |6.0",
        "longer than the horizon",
    ),
    // distinct wheels that cannot be honoured; candidate lists with repeats
    case(
        &[
            ("per_platoon = [1, 2]", "per_platoon = [1, 3]"),
            (
                "distinct_wheels = false",
                "distinct_wheels = true\nwheels = [1, 2]",
            ),
        ],
        "distinct_wheels = |true",
        "cannot be honoured",
    ),
    case(
        &[
            ("per_platoon = [1, 2]", "per_platoon = [5, 5]"),
            ("distinct_wheels = false", "distinct_wheels = true"),
        ],
        "distinct_wheels = |true",
        "only 4 candidate wheels",
    ),
    case(
        &[("distinct_wheels = false", "wheels = [1, 1]")],
        "wheels = |[1, 1]",
        "listed twice",
    ),
    // output names that leave results/, nest folders or are empty
    case(
        &[("name = \"bad-input\"", "name = \"../../escaped\"")],
        "name = |\"../../escaped\"",
        "name:",
    ),
    case(
        &[("name = \"bad-input\"", "name = \"a/b\"")],
        "name = |\"a/b\"",
        "'/'",
    ),
    case(
        &[("name = \"bad-input\"", "name = \"\"")],
        "name = |\"\"",
        "must not be empty",
    ),
    case(
        &[("name = \"bad-input\"", "name = \".hidden\"")],
        "name = |\".hidden\"",
        "must not start",
    ),
    case(
        &[("name = \"bad-input\"", "name = \"a\\\\b\"")],
        "name = |\"a",
        "'\\\\'",
    ),
    // work that can never finish on one machine
    case(
        &[("runs = 4", "runs = 1000000000000")],
        "runs = |1000000000000",
        "--allow-huge",
    ),
    // a rare-failure table out of its ranges, or asking for what is not there
    case(
        &[("[fdi]", "[rare]\nevent = \"crash\"\n\n[fdi]")],
        "event = |\"crash\"",
        "rare.event: expected",
    ),
    case(
        &[(
            "[fdi]",
            "[rare]\nevent = \"collision\"\nmethod = \"splitting\"\n\n[fdi]",
        )],
        "method = |\"splitting\"",
        "not implemented yet",
    ),
    case(
        &[(
            "[fdi]",
            "[rare]\nevent = \"collision\"\nmethod = \"guess\"\n\n[fdi]",
        )],
        "method = |\"guess\"",
        "rare.method: expected",
    ),
    case(
        &[(
            "[fdi]",
            "[rare]\nevent = \"failed\"\nrelative_error = 1.5\n\n[fdi]",
        )],
        "relative_error = |1.5",
        "rare.relative_error must be between 0 and 1",
    ),
    case(
        &[("[fdi]", "[rare]\nevent = \"failed\"\nmax_runs = 0\n\n[fdi]")],
        "max_runs = |0",
        "rare.max_runs must be a whole number",
    ),
    case(
        &[(
            "[fdi]",
            "[rare]\nevent = \"failed\"\nstage_runs = 5\n\n[fdi]",
        )],
        "stage_runs = |5",
        "rare.stage_runs must be a whole number from 10",
    ),
    case(
        &[("[fdi]", "[rare]\nevent = \"failed\"\nelite = 0.9\n\n[fdi]")],
        "elite = |0.9",
        "rare.elite must be in (0, 0.5]",
    ),
    case(
        &[(
            "[fdi]",
            "[rare]\nevent = \"failed\"\ndefensive = 0\n\n[fdi]",
        )],
        "defensive = |0",
        "rare.defensive must be between 0 and 1",
    ),
    case(
        &[(
            "[fdi]",
            "[rare]\nevent = \"failed\"\nsmoothing = 0\n\n[fdi]",
        )],
        "smoothing = |0",
        "rare.smoothing must be in (0, 1]",
    ),
    case(
        &[(
            "[fdi]",
            "[rare]\nevent = \"failed\"\npolicy = \"remove-vehicle\"\n\n[fdi]",
        )],
        "policy = |\"remove-vehicle\"",
        "not one of the campaign's policies (paper, none)",
    ),
    case(
        &[
            ("[fdi]", "[rare]\nevent = \"failed\"\n\n[fdi]"),
            ("r1 = 1.0", "roc = { levels = 4 }\nr1 = 1.0"),
        ],
        "roc = |{",
        "a [rare] campaign with a threshold ROC",
    ),
];

#[test]
fn every_bad_campaign_file_is_refused_located_and_writes_nothing() {
    // the base file is good, so each case fails for its own edit
    CampaignSpec::parse(Path::new("bad.toml"), GOOD).expect("GOOD parses");
    for (i, c) in FILE_CASES.iter().enumerate() {
        let text = edit(GOOD, c.edits);
        let loc = location("bad.toml", &text, c.at);
        assert_refused(
            &format!("file case {i} ({})", c.at),
            &[("bad.toml", &text)],
            &["campaign", "run", "bad.toml", "--backend", "cpu"],
            &[],
            &[&loc, c.says],
        );
    }
}

/// A flag case: arguments (the campaign file is GOOD as `good.toml`, an
/// existing plain file is `file.txt`), environment, phrases of the message.
struct FlagCase {
    args: &'static [&'static str],
    env: &'static [(&'static str, &'static str)],
    says: &'static [&'static str],
}

const fn flags(args: &'static [&'static str], says: &'static [&'static str]) -> FlagCase {
    FlagCase {
        args,
        env: &[],
        says,
    }
}

const RUN: &str = "good.toml";

const FLAG_CASES: &[FlagCase] = &[
    // negative and zero counts name the flag and say what is expected
    flags(
        &["campaign", "run", RUN, "--runs", "-1"],
        &["'--runs <RUNS>'", "positive whole number"],
    ),
    flags(
        &["campaign", "run", RUN, "--runs", "0"],
        &["'--runs <RUNS>'", "positive"],
    ),
    flags(
        &["campaign", "run", RUN, "--runs", "1.5"],
        &["'--runs <RUNS>'"],
    ),
    flags(
        &["campaign", "run", RUN, "--seed", "-1"],
        &["'--seed <SEED>'", "non-negative"],
    ),
    flags(
        &["campaign", "run", RUN, "--threads", "0"],
        &["'--threads <THREADS>'", "1 to 1024"],
    ),
    flags(
        &["campaign", "run", RUN, "--threads", "-2"],
        &["'--threads <THREADS>'"],
    ),
    flags(
        &["campaign", "run", RUN, "--threads", "1025"],
        &["'--threads <THREADS>'", "1 to 1024"],
    ),
    flags(
        &["campaign", "run", RUN, "--chunk", "-1"],
        &["'--chunk <CHUNK>'"],
    ),
    flags(
        &["campaign", "run", RUN, "--chunk", "1000001"],
        &["'--chunk <CHUNK>'"],
    ),
    flags(
        &[
            "campaign",
            "run",
            RUN,
            "--shard-from-env",
            "--shard-count",
            "0",
        ],
        &["'--shard-count <N>'"],
    ),
    flags(
        &["campaign", "run", RUN, "--shard", "4/3"],
        &["--shard 4/3"],
    ),
    // sharding from the environment: the message names the variables, not "shard 5/3"
    FlagCase {
        args: &["campaign", "run", RUN, "--shard-from-env"],
        env: &[
            ("SLURM_ARRAY_TASK_ID", "4"),
            ("SLURM_ARRAY_TASK_COUNT", "3"),
        ],
        says: &["SLURM_ARRAY_TASK_ID=4", "array of 3 tasks", "from 0 to 2"],
    },
    FlagCase {
        args: &["campaign", "run", RUN, "--shard-from-env"],
        env: &[
            ("SLURM_ARRAY_TASK_ID", "4"),
            ("SLURM_ARRAY_TASK_MIN", "1"),
            ("SLURM_ARRAY_TASK_MAX", "3"),
        ],
        says: &["SLURM_ARRAY_TASK_ID=4", "from 1 to 3"],
    },
    FlagCase {
        args: &[
            "campaign",
            "run",
            RUN,
            "--shard-from-env",
            "--shard-count",
            "3",
        ],
        env: &[("JOB_COMPLETION_INDEX", "3")],
        says: &["JOB_COMPLETION_INDEX=3", "--shard-count 3", "from 0 to 2"],
    },
    // --out naming a file, or a folder inside a file
    flags(
        &["campaign", "run", RUN, "--out", "file.txt"],
        &["--out file.txt", "a file exists"],
    ),
    flags(
        &["campaign", "run", RUN, "--out", "file.txt/sub"],
        &["--out file.txt/sub", "is a file"],
    ),
    flags(
        &["campaign", "run", RUN, "--out", "file.txt", "--resume"],
        &["--out file.txt", "a file exists"],
    ),
    flags(
        &["scenario", "normal", "--out", "file.txt"],
        &["--out file.txt", "a file exists"],
    ),
    flags(
        &["campaign", "merge", "somewhere", "--out", "file.txt"],
        &["--out file.txt"],
    ),
    // more runs than one process should take on: say what it would take
    flags(
        &["campaign", "run", RUN, "--runs", "1000000000000"],
        &[
            "--runs 1000000000000",
            "platoon-steps",
            "--shard K/N (N >= 100000)",
            "--allow-huge",
        ],
    ),
    flags(
        &[
            "campaign", "run", RUN, "--runs", "20000001", "--shard", "2/2",
        ],
        &[
            "--runs 20000001",
            "10000001 runs in one process",
            "(N >= 3)",
        ],
    ),
    // scenario horizons: the time series would not fit, not whole steps, no end
    flags(
        &["scenario", "normal", "--duration", "1e12"],
        &[
            "--duration 1000000000000",
            "PB in memory",
            "limit of 1.0 GiB",
        ],
    ),
    flags(
        &["scenario", "normal", "--duration", "60.0005"],
        &["--duration", "whole number of steps"],
    ),
    flags(
        &["scenario", "normal", "--dt", "1e-320"],
        &["--dt", "limit of 10000000 steps"],
    ),
    flags(
        &["scenario", "normal", "--duration", "1001", "--dt", "0.0001"],
        &["--duration", "limit of 10000000 steps"],
    ),
    // bench: zero, negative and unbounded sizes
    flags(&["bench", "--threads", "0"], &["'--threads <THREADS>'"]),
    flags(
        &["bench", "--workgroup-size", "0"],
        &["'--workgroup-size <WORKGROUP_SIZE>'"],
    ),
    flags(
        &["bench", "--workgroup-size", "64,0"],
        &["'--workgroup-size <WORKGROUP_SIZE>'"],
    ),
    flags(
        &["bench", "--workgroup-size", "2048"],
        &["'--workgroup-size <WORKGROUP_SIZE>'"],
    ),
    flags(&["bench", "--platoons", "0"], &["'--platoons <PLATOONS>'"]),
    flags(&["bench", "--platoons", "-5"], &["'--platoons <PLATOONS>'"]),
    flags(
        &["bench", "--platoons", "1048577"],
        &["'--platoons <PLATOONS>'"],
    ),
    flags(
        &["bench", "--duration", "-1"],
        &["'--duration <DURATION>'", "positive"],
    ),
    flags(
        &["bench", "--duration", "1e30"],
        &["--duration", "limit of 10000000 steps"],
    ),
    flags(
        &["bench", "--duration", "0.0005"],
        &["--duration", "shorter than one step"],
    ),
    flags(&["bench", "--repeat", "0"], &["'--repeat <REPEAT>'"]),
];

#[test]
fn every_bad_flag_is_refused_naming_the_flag_and_writes_nothing() {
    for (i, c) in FLAG_CASES.iter().enumerate() {
        assert_refused(
            &format!("flag case {i}"),
            &[(RUN, GOOD), ("file.txt", "not a folder\n")],
            c.args,
            c.env,
            c.says,
        );
    }
}

const WHEEL: &str = "model w\n1 j\nSe U -> j\nR R = REPLACE <- j\nDf:i@j\n";

#[test]
fn bad_model_files_are_refused_located() {
    let deep = format!("R R = {}x{} <- j", "(".repeat(200_000), ")".repeat(200_000));
    let minus = format!("R R = {}x <- j", "-".repeat(200_000));
    let cases: Vec<(String, String, &str)> = vec![
        // a depth limit instead of a stack overflow
        (
            WHEEL.replace("R R = REPLACE <- j", &deep),
            "4:71".into(),
            "nested deeper than 64",
        ),
        (
            WHEEL.replace("R R = REPLACE <- j", &minus),
            "4:71".into(),
            "nested deeper than 64",
        ),
        // unknown functions
        (
            WHEEL.replace("REPLACE", "foo(x)"),
            "4:7".into(),
            "unknown function 'foo'",
        ),
        (
            WHEEL.replace("REPLACE", "2*cosh(x)"),
            "4:9".into(),
            "unknown function 'cosh'",
        ),
        // a causal conflict (two flow sources on a 1-junction) points at the second source
        (
            "model c\n1 j\nSf F1 -> j\nSf F2 -> j\nR R <- j\nDf:v@j\n".into(),
            "4:4".into(),
            "causal conflict",
        ),
    ];
    for (text, at, says) in &cases {
        assert_refused(
            says,
            &[("m.bg", text)],
            &["fsm", "m.bg"],
            &[],
            &[&format!("m.bg:{at}: "), says],
        );
    }
    // the limit itself and every known function are accepted
    let ok = |e: &str| {
        let g = platoon::bondgraph::parse_model(&WHEEL.replace("REPLACE", e), Path::new("m.bg"));
        assert!(g.is_ok(), "{e}: {:?}", g.err());
    };
    ok(&format!("{}R_m{}", "(".repeat(64), ")".repeat(64)));
    for f in platoon::bondgraph::expr::FUNCTIONS {
        ok(&format!("R_m*{f}(1)"));
    }
}

// ------------------------------------------------- ranges, through the library

fn parse(text: &str) -> Result<CampaignSpec, Error> {
    CampaignSpec::parse(Path::new("p.toml"), text)
}

/// The (line, column) of a refusal, panicking on acceptance or another error.
fn refused_at(text: &str, what: &str) -> (usize, usize, String) {
    match parse(text) {
        Err(Error::Input {
            line,
            column,
            message,
            ..
        }) => (line, column, message),
        other => panic!("{what}: expected a located refusal, got {other:?}"),
    }
}

/// A campaign with one fault component `c` of magnitude `[lo, hi]`.
fn one_component(c: Component, lo: f64, hi: f64, modes: &str) -> String {
    format!(
        "[campaign]\nname = \"m\"\nruns = 2\nseed = 1\nduration_s = 5.0\npolicies = [\"paper\"]\n\n\
         [faults]\nper_platoon = [1, 1]\nonset_s = [1.0, 2.0]\n{modes}\n\
         [faults.components]\n\"{n}\" = 1.0\n\n[faults.magnitude]\n\"{n}\" = [{lo:?}, {hi:?}]\n",
        n = c.name()
    )
}

#[test]
fn magnitude_ranges_are_physical_over_their_whole_range() {
    // where the range's value starts: the last line, after "= "
    let at = |t: &str| {
        let (n, l) = t.lines().enumerate().last().unwrap();
        (n + 1, l.find("= [").unwrap() + 3)
    };
    // (component, sensor modes, lowest, whether the lowest itself is refused, highest)
    let gain = "sensor_modes = { gain = 1 }";
    let bias = "sensor_modes = { bias = 1 }";
    let both = "sensor_modes = { bias = 1, gain = 1, stuck = 1 }";
    let table: Vec<(Component, &str, f64, bool, f64)> = vec![
        (Component::Um, "", -1.0, false, 1.0),
        (Component::K, "", -1.0, false, 1.0),
        (Component::Rm, "", -1.0, true, MAX_RELATIVE_MAGNITUDE),
        (Component::Lm, "", -1.0, true, MAX_RELATIVE_MAGNITUDE),
        (Component::Ja, "", -1.0, true, MAX_RELATIVE_MAGNITUDE),
        (Component::Ra, "", -1.0, false, MAX_RELATIVE_MAGNITUDE),
        (Component::Tau, "", 0.0, false, MAX_TAU),
        (
            Component::SensorI,
            bias,
            -MAX_SENSOR_BIAS,
            false,
            MAX_SENSOR_BIAS,
        ),
        (
            Component::SensorW,
            bias,
            -MAX_SENSOR_BIAS,
            false,
            MAX_SENSOR_BIAS,
        ),
        (
            Component::SensorI,
            gain,
            -1.0,
            false,
            MAX_RELATIVE_MAGNITUDE,
        ),
        (
            Component::SensorW,
            gain,
            -1.0,
            false,
            MAX_RELATIVE_MAGNITUDE,
        ),
        (
            Component::SensorW,
            both,
            -1.0,
            false,
            MAX_RELATIVE_MAGNITUDE,
        ),
    ];
    for (c, modes, lo, lo_open, hi) in table {
        let what = |a: f64, b: f64| format!("{} {modes} [{a}, {b}]", c.name());
        // inside: the closed ends themselves, points across the range
        let first = if lo_open { lo + 1e-9 } else { lo };
        let inside: Vec<f64> = (0..=20)
            .map(|k| first + (hi - first) * k as f64 / 20.0)
            .collect();
        for w in inside.windows(2) {
            parse(&one_component(c, w[0], w[1], modes))
                .unwrap_or_else(|e| panic!("{}: {e}", what(w[0], w[1])));
        }
        parse(&one_component(c, first, hi, modes)).unwrap();
        // outside, on either end, by small and astronomical amounts
        let mut outside = vec![hi * (1.0 + 1e-9) + 1e-12, hi + 1.0, hi * 10.0, 1e300];
        outside.extend([lo - 1e-9, lo - 1.0, -1e300]);
        if lo_open {
            outside.push(lo);
        }
        for x in outside {
            let (a, b) = if x > hi { (first, x) } else { (x, hi) };
            let text = one_component(c, a, b, modes);
            let (l, col, m) = refused_at(&text, &what(a, b));
            assert_eq!((l, col), at(&text), "{}: {m}", what(a, b));
            assert!(m.contains("must lie in"), "{}: {m}", what(a, b));
        }
    }
}

/// GOOD with `key = value` in place of the line that starts with `key =`.
fn set(key: &str, value: &str) -> String {
    GOOD.lines()
        .map(|l| {
            if l.starts_with(&format!("{key} =")) {
                format!("{key} = {value}")
            } else {
                l.to_string()
            }
        })
        .collect::<Vec<_>>()
        .join("\n")
}

fn line_of(text: &str, key: &str) -> usize {
    text.lines()
        .position(|l| l.starts_with(&format!("{key} =")))
        .unwrap()
        + 1
}

#[test]
fn horizons_are_whole_steps_up_to_the_step_limit() {
    for dt in [1e-4f64, 2.5e-4, 5e-4, 1e-3] {
        let dts = format!("{dt:?}");
        let with = |d: f64| {
            set("duration_s", &format!("{d:?}")).replace("dt_s = 0.001", &format!("dt_s = {dts}"))
        };
        // whole steps, the limit itself included, are accepted (from the
        // last onset, 2 s, on)
        let from = (2.0 / dt).ceil() as u64;
        for n in [from, from + 1, from + 12_345, MAX_STEPS] {
            let d = n as f64 * dt;
            assert_eq!(horizon_steps(d, dt), Ok(n), "{n} x {dt}");
            parse(&with(d)).unwrap_or_else(|e| panic!("{n} x {dt}: {e}"));
        }
        // fractions of a step, and one step beyond the limit, are not
        for n in [10, 12_345, 1_000_000] {
            for frac in [0.1, 0.5, 0.9] {
                let text = with((n as f64 + frac) * dt);
                let (l, _, m) = refused_at(&text, "fraction");
                assert_eq!(l, line_of(&text, "duration_s"));
                assert!(m.contains("whole number of steps"), "{m}");
            }
        }
        for n in [MAX_STEPS + 1, MAX_STEPS * 10, u64::MAX] {
            let text = with(n as f64 * dt);
            let (l, _, m) = refused_at(&text, "beyond");
            assert_eq!(l, line_of(&text, "duration_s"));
            assert!(m.contains("above the limit"), "{m}");
        }
    }
}

#[test]
fn onsets_debounce_and_progress_edges() {
    // onsets between 0 and the horizon (5 s), both ends included
    for (v, ok) in [
        ("[0.0, 5.0]", true),
        ("[0.0, 0.0]", true),
        ("[5.0, 5.0]", true),
        ("[-1e-9, 1.0]", false),
        ("[-5.0, -1.0]", false),
        ("[1.0, 5.000001]", false),
        ("[1.0, 1e300]", false),
    ] {
        let text = set("onset_s", v);
        match parse(&text) {
            Ok(_) => assert!(ok, "onset_s = {v} accepted"),
            Err(e) => {
                assert!(!ok, "onset_s = {v}: {e}");
                assert_eq!(refused_at(&text, v).0, line_of(&text, "onset_s"));
            }
        }
    }
    // debounce from 1 to the 500 diagnosis samples of 5 s
    for d in 0..=3 {
        assert_eq!(
            parse(&set("debounce", &d.to_string())).is_ok(),
            d >= 1,
            "{d}"
        );
    }
    for d in [499, 500, 501, 10_000, i64::MAX] {
        assert_eq!(
            parse(&set("debounce", &d.to_string())).is_ok(),
            d <= 500,
            "{d}"
        );
    }
    assert!(parse(&set("debounce", "-1")).is_err());
    // progress thresholds: 0 <= min <= nominal
    for (min, nominal, ok) in [
        ("0.0", "0.0", true),
        ("0.0", "0.99", true),
        ("0.99", "0.99", true),
        ("-1e-12", "0.99", false),
        ("-0.5", "-0.1", false),
        ("0.5", "0.4", false),
        ("nan", "0.99", false),
        ("0.5", "inf", false),
    ] {
        let text = set("min_progress", min).replace(
            "nominal_progress = 0.99",
            &format!("nominal_progress = {nominal}"),
        );
        assert_eq!(parse(&text).is_ok(), ok, "min {min}, nominal {nominal}");
    }
}

#[test]
fn output_names_stay_one_folder_under_results() {
    for good in ["a", "bad-input", "quick_2.v1", "A9", &"x".repeat(64)] {
        parse(&set("name", &format!("{good:?}"))).unwrap_or_else(|e| panic!("{good}: {e}"));
        let dir = platoon::store::default_out_dir(good);
        assert_eq!(dir.parent(), Some(Path::new("results")), "{good}");
        assert!(dir.file_name().unwrap().to_str().unwrap().starts_with(good));
    }
    for bad in [
        "",
        "../../escaped",
        "a/b",
        "/abs",
        ".",
        "..",
        ".hidden",
        "-flag",
        "a b",
        "a\\b",
        "é",
        "a\nb",
        &"x".repeat(65),
    ] {
        let text = set("name", &format!("{bad:?}"));
        let (l, c, m) = refused_at(&text, bad);
        assert_eq!((l, c), (2, 8), "{bad:?}: {m}");
        // and a library caller passing it anyway still stays under results/
        let dir = platoon::store::default_out_dir(bad);
        assert_eq!(dir.parent(), Some(Path::new("results")), "{bad:?}");
        assert_eq!(dir.components().count(), 2, "{bad:?}");
    }
}

#[test]
fn the_run_limit_is_per_process_and_can_be_lifted() {
    let spec = parse(GOOD).unwrap();
    for n in [1, 1000, MAX_RUNS_PER_PROCESS] {
        assert!(spec.check_work(n, false).is_ok(), "{n}");
    }
    for n in [MAX_RUNS_PER_PROCESS + 1, 1_000_000_000_000, u64::MAX] {
        let m = spec.check_work(n, false).unwrap_err().message;
        assert!(
            m.contains("platoon-steps") && m.contains("--allow-huge"),
            "{m}"
        );
        assert!(spec.check_work(n, true).is_ok(), "{n} with --allow-huge");
    }
    // 1e12 runs x 3 lanes x 5000 steps
    let m = spec
        .check_work(1_000_000_000_000, false)
        .unwrap_err()
        .message;
    assert!(m.contains("1.500e16 platoon-steps"), "{m}");
}

#[test]
fn scenario_horizons_fit_in_memory_and_in_steps() {
    let spec = |d: f64, dt: f64| {
        let mut s = ScenarioSpec::seed(ScenarioName::Normal);
        s.run.duration = d;
        s.run.dt = dt;
        s.output_period = s.output_period.max(dt);
        s
    };
    // the seed's runs and the step limit itself at the default step
    for d in [60.0, 90.0, 3600.0, MAX_STEPS as f64 * 1e-3] {
        spec(d, 1e-3)
            .validate()
            .unwrap_or_else(|e| panic!("{d}: {e}"));
    }
    let e = spec(MAX_STEPS as f64 * 1e-3 + 1e-3, 1e-3)
        .validate()
        .unwrap_err();
    assert!(e.to_string().contains("limit of 10000000 steps"), "{e}");
    // with a 4 ms step the series' memory binds first: refused with its size
    // (thresholds wide enough for the diagnoser to take a 4 ms step)
    let mut fits = spec(12_000.0, 4e-3);
    fits.run.thresholds.r1 = 1e3;
    fits.run.thresholds.r2 = 1e3;
    assert!(fits.timeseries_bytes() <= MAX_TIMESERIES_BYTES as f64);
    fits.validate().unwrap();
    let big = spec(20_000.0, 4e-3);
    assert!(big.timeseries_bytes() > MAX_TIMESERIES_BYTES as f64);
    let m = big.validate().unwrap_err().to_string();
    assert!(
        m.contains("GiB in memory") && m.contains("--duration"),
        "{m}"
    );
    let m = spec(1e12, 1e-3).validate().unwrap_err().to_string();
    assert!(m.contains("PB in memory"), "{m}");
}

#[test]
fn shipped_and_test_campaigns_are_still_accepted() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let mut n = 0;
    for dir in ["campaigns", "tests/data"] {
        for e in std::fs::read_dir(root.join(dir)).unwrap() {
            let p = e.unwrap().path();
            if p.extension().is_some_and(|x| x == "toml") {
                CampaignSpec::load(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
                n += 1;
            }
        }
    }
    assert!(n >= 5, "{n} campaign files");
}

#[test]
fn flags_at_their_limits_are_accepted() {
    // a whole small campaign at the edges: one run, one thread, the largest chunk, seed 0
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join(RUN), GOOD).unwrap();
    let o = platoon_env(
        dir.path(),
        &[
            "campaign",
            "run",
            RUN,
            "--backend",
            "cpu",
            "--runs",
            "1",
            "--threads",
            "1",
            "--chunk",
            "1000000",
            "--seed",
            "0",
            "--out",
            "out",
        ],
        &[],
    );
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(0), "{stderr}");
    assert!(dir.path().join("out/summary.json").is_file());
    // the default output folder is one level under results/, named by the campaign
    let o = platoon_env(
        dir.path(),
        &[
            "campaign",
            "run",
            RUN,
            "--backend",
            "cpu",
            "--runs",
            "1",
            "--threads",
            "1024",
        ],
        &[],
    );
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let made: Vec<_> = std::fs::read_dir(dir.path().join("results"))
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .collect();
    assert!(
        made.len() == 1 && made[0].starts_with("bad-input-"),
        "{made:?}"
    );
}

/// A campaign that overrides one parameter: `[table]` `key = value`.
fn with_param(table: &str, key: &str, value: f64) -> String {
    format!(
        "[campaign]\nname = \"p\"\nruns = 2\nseed = 1\nduration_s = 5.0\npolicies = [\"paper\"]\n\n\
         [{table}]\n{key} = {value:?}\n"
    )
}

#[test]
fn parameter_overrides_are_plausible_or_refused_at_their_line() {
    use platoon::model::params::{MAX_GAP, MAX_VOLTAGE, PLAUSIBLE_FACTOR};
    use platoon::model::Params;
    let d = Params::default();
    let (v, m, p) = (&d.vehicle, &d.vehicle.motor, &d.platoon);
    // (table, key, default, may be zero)
    let cases = [
        ("vehicle", "mass", v.mass, false),
        ("vehicle", "yaw_inertia", v.yaw_inertia, false),
        ("vehicle", "a", v.a, false),
        ("vehicle", "wheel_radius", v.wheel_radius, false),
        ("vehicle", "mu", v.mu, false),
        ("vehicle", "c_x", v.c_x, false),
        ("vehicle", "c_y", v.c_y, false),
        ("vehicle", "c_rr", v.c_rr, true),
        ("vehicle", "c_aero", v.c_aero, true),
        ("vehicle.motor", "r_m", m.r_m, false),
        ("vehicle.motor", "l_m", m.l_m, false),
        ("vehicle.motor", "k", m.k, false),
        ("vehicle.motor", "r_a", m.r_a, true),
        ("vehicle.motor", "j_a", m.j_a, false),
        ("platoon", "k_s", p.k_s, true),
        ("platoon", "b_s", p.b_s, true),
        ("platoon", "lane_width", p.lane_width, false),
    ];
    for (table, key, def, zero_ok) in cases {
        let mut bad = vec![def * PLAUSIBLE_FACTOR * 1.01, 1e300, f64::MAX];
        if !zero_ok {
            bad.push(def / PLAUSIBLE_FACTOR / 1.01);
        }
        for x in bad {
            let text = with_param(table, key, x);
            let (l, _, msg) = refused_at(&text, key);
            assert_eq!(l, 9, "{table}.{key} = {x}: located at its line: {msg}");
            assert!(msg.contains(key), "{table}.{key} = {x}: {msg}");
        }
        // the edge of the range itself is not refused as implausible (it may
        // still be refused for the step it needs, a different reason)
        for x in [def * PLAUSIBLE_FACTOR, def / PLAUSIBLE_FACTOR] {
            match parse(&with_param(table, key, x)) {
                Ok(_) => {}
                Err(e) => assert!(
                    !e.to_string().contains("plausible"),
                    "{table}.{key} = {x}: {e}"
                ),
            }
        }
    }
    // accepted outright, well inside
    for (table, key, x) in [
        ("vehicle", "mass", v.mass * 2.0),
        ("vehicle.motor", "r_m", m.r_m * 0.5),
        ("platoon", "k_s", 0.0),
        ("platoon", "u_lead", MAX_VOLTAGE / 20.0),
    ] {
        parse(&with_param(table, key, x)).unwrap_or_else(|e| panic!("{key} = {x}: {e}"));
    }
    for (key, x) in [
        ("u_min", -MAX_VOLTAGE * 1.01),
        ("u_max", MAX_VOLTAGE * 1.01),
        ("u_lead", 1e300),
        ("alpha_e", 1.6),
        ("alpha_e", -2.0),
    ] {
        let (l, _, msg) = refused_at(&with_param("platoon", key, x), key);
        assert_eq!(l, 9, "{key} = {x}: {msg}");
    }
    let gaps = "[campaign]\nname = \"p\"\nruns = 2\nseed = 1\nduration_s = 5.0\npolicies = [\"paper\"]\n\n[platoon]\ninitial_gaps = [7.0, 20000.0, 6.5]\n";
    let (_, _, msg) = refused_at(gaps, "gaps");
    assert!(msg.contains(&format!("{MAX_GAP}")), "{msg}");
}
