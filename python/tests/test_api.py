"""Tests of the `platoon` Python package (run by tests/it/python_package.rs,
or directly: PLATOON_BIN=target/debug/platoon python -m pytest python/tests -q).

PLATOON_BIN: the CLI binary, for the byte-identity checks against the CLI.
"""

import os
import signal
import subprocess
import sys
import textwrap
import threading
import time
from pathlib import Path

import pytest

import platoon

ROOT = Path(__file__).resolve().parents[2]
QUICK = ROOT / "campaigns" / "quick.toml"
BIN = os.environ.get("PLATOON_BIN")

# a small, fast campaign: quick.toml's faults, 8 runs of 2 policies, 10 s horizon
import tomllib  # noqa: E402  (Python 3.11+; the package itself needs 3.9+)

with open(QUICK, "rb") as _f:
    SMALL = tomllib.load(_f)
SMALL["campaign"].update(
    name="small", runs=8, seed=7, duration_s=10.0, policies=["paper", "none"]
)
SMALL["faults"]["onset_s"] = [2.0, 6.0]


def cli(*args, check=True):
    if not BIN:
        pytest.skip("PLATOON_BIN is not set")
    r = subprocess.run([BIN, "-q", *map(str, args)], capture_output=True, text=True)
    if check and r.returncode != 0:
        raise AssertionError(f"{args}: exit {r.returncode}: {r.stderr}")
    return r


def test_run_campaign_from_a_path_gives_typed_frames(tmp_path):
    res = platoon.run_campaign(QUICK, runs=6, backend="cpu", out=tmp_path / "q", progress=False)
    assert res.out == tmp_path / "q"
    runs, faults, summary = res.runs, res.faults, res.summary
    pols = ["paper", "none", "free-faulty-only", "remove-vehicle"]
    assert len(runs) == 6 * len(pols)
    assert list(runs["run"]) == [r for r in range(6) for _ in pols]
    assert list(runs["policy"].astype(str)) == pols * 6
    assert str(runs["run"].dtype) == "int64"
    for c in ("collision", "lane_departure", "false_alarm"):
        assert runs[c].dtype == bool, c
    for c in ("progress_ratio", "first_detection_delay_s", "min_gap_m", "max_abs_y_m",
              "collision_margin_m", "lane_margin_m", "progress_margin",
              "max_spacing_error_m", "spacing_amplification", "min_ttc_s",
              "speed_undershoot_m_s", "speed_overshoot_m_s"):
        assert runs[c].dtype == "float64", c
    # one peak spacing error per vehicle, the largest of them the row's
    assert all(len(e) == n for e, n in zip(runs["spacing_errors_m"], runs["vehicles"]))
    assert all(max(e) == m for e, m in zip(runs["spacing_errors_m"], runs["max_spacing_error_m"]))
    assert (runs["min_ttc_s"] >= 0).all()
    assert len(res.summary_json["policies"]["paper"]["string"]["spacing_error_by_vehicle_m"]) == 4
    # a failure of a kind is its margin at (collision) or below 0
    assert (runs["collision"] == (runs["collision_margin_m"] <= 0)).all()
    assert (runs["lane_departure"] == (runs["lane_margin_m"] < 0)).all()
    assert (runs["progress_margin"] == runs["progress_ratio"] - 0.75).all()
    for c in ("vehicles_removed", "faults_injected", "faults_detected", "wheels_freed"):
        assert str(runs[c].dtype) == "int64", c
    assert str(runs["outcome"].dtype) == "category"
    assert str(runs["twin_outcome"].dtype) == "category"
    # no spread: every fault-free twin is nominal, every failure the faults'
    assert set(runs["twin_outcome"].astype(str)) == {"nominal"}
    assert (runs["twin_failure"] == "").all()
    assert res.warnings == []
    att = res.attributable
    assert list(att["policy"]) == pols
    for p in pols:
        row = att[att["policy"] == p].iloc[0]
        failed = ((runs["policy"] == p) & (runs["outcome"] == "failed")).sum()
        assert row["k"] == failed and row["n"] == 6 and row["failed_with_twin"] == 0
    pairs = res.attributable_paired
    assert len(pairs) == len(pols) * (len(pols) - 1)
    assert str(pairs["difference"].dtype) == "float64"
    # one fault per platoon in quick.toml
    assert len(faults) == 6 and (runs["faults_injected"] == 1).all()
    assert faults["magnitude"].dtype == "float64"
    assert set(summary.columns) == {"policy", "metric", "estimate", "ci_low", "ci_high", "n"}
    sj = res.summary_json
    assert set(sj["policies"]) == set(pols)
    # the summary's success counts are those of the runs frame
    for p in pols:
        ok = runs[(runs["policy"] == p) & runs["outcome"].isin(["nominal", "degraded"])]
        row = summary[(summary["policy"] == p) & (summary["metric"] == "success")].iloc[0]
        assert row["n"] == 6
        assert row["estimate"] == pytest.approx(len(ok) / 6)


def test_detectability_frame_is_the_summary_block(tmp_path):
    res = platoon.run_campaign(SMALL, backend="cpu", out=tmp_path / "x", progress=False)
    d = res.detectability
    block = res.summary_json["detectability"]["components"]
    assert list(d.columns) == [
        "component", "peak_ratio", "fault_free_ratio", "revealed", "verdict",
        "revealed_cases", "cases",
    ]
    assert set(d["component"]) == set(block)
    assert d["revealed"].dtype == bool
    by = d.set_index("component")
    # L_m enters only through L di/dt, which the start-up and cruise hardly excite
    assert by.loc["L_m", "verdict"] == "no" and by.loc["L_m", "peak_ratio"] < 1.0
    assert by.loc["U_m", "verdict"] == "yes" and by.loc["U_m", "peak_ratio"] > 1.0
    for p, ps in res.summary_json["policies"].items():
        for c, cov in ps["coverage"].items():
            assert cov["excitation"]["peak_ratio"] == block[c]["peak_ratio"], (p, c)


def test_a_dict_campaign_is_stored_as_toml_and_equals_the_file(tmp_path):
    res = platoon.run_campaign(SMALL, backend="cpu", out=tmp_path / "d", progress=False)
    stored = (res.out / "campaign.toml").read_text()
    assert 'name = "small"' in stored
    f = tmp_path / "small.toml"
    f.write_text(stored)
    again = platoon.run_campaign(f, backend="cpu", out=tmp_path / "f", progress=False)
    assert (again.out / "runs.csv").read_bytes() == (res.out / "runs.csv").read_bytes()
    assert len(res.runs) == 8 * 2


def test_runs_csv_is_byte_identical_to_the_cli(tmp_path):
    f = tmp_path / "small.toml"
    f.write_text(
        platoon._platoon.toml_of_json(__import__("json").dumps(SMALL))
    )
    cli("campaign", "run", f, "--backend", "cpu", "--out", tmp_path / "cli")
    res = platoon.run_campaign(f, backend="cpu", out=tmp_path / "py", progress=False)
    for name in ("runs.csv", "faults.csv", "summary.csv", "campaign.toml"):
        assert (res.out / name).read_bytes() == (tmp_path / "cli" / name).read_bytes(), name


def test_out_none_is_a_temporary_folder_kept_by_the_result():
    res = platoon.run_campaign(SMALL, runs=2, backend="cpu", progress=False)
    out = res.out
    assert (out / "runs.csv").exists()
    del res
    import gc

    gc.collect()
    assert not out.exists()


def test_progress_callable_sees_every_chunk(tmp_path):
    seen = []
    platoon.run_campaign(
        SMALL, backend="cpu", out=tmp_path / "p", chunk=2, progress=lambda d, t, r: seen.append((d, t, r))
    )
    # every chunk's end, in order; between them (as runs finish inside a
    # chunk, when a chunk outlasts 0.2 s) only counts strictly inside it
    ends = [(0, 8, 0), (2, 8, 0), (4, 8, 0), (6, 8, 0), (8, 8, 0)]
    assert [x for x in seen if x in ends] == ends, seen
    assert [d for d, _, _ in seen] == sorted(d for d, _, _ in seen), seen
    assert all(t == 8 and r == 0 for _, t, r in seen), seen
    assert len(set(seen)) == len(seen), seen


def test_progress_inside_one_long_chunk_and_the_cpu_kernel(tmp_path):
    # one chunk of 24 runs on one thread, one platoon at a time: long
    # enough (seconds) to be reported as its runs finish
    seen = []
    res = platoon.run_campaign(
        SMALL, runs=24, backend="cpu", threads=1, cpu_kernel="scalar", chunk=24,
        out=tmp_path / "s", progress=lambda d, t, r: seen.append(d),
    )
    assert seen[0] == 0 and seen[-1] == 24, seen
    inside = [d for d in seen if 0 < d < 24]
    assert inside, f"no progress inside the chunk: {seen}"
    assert inside == sorted(set(inside)), seen
    # the scalar kernel's rows are the SIMD kernel's, bit for bit
    simd = platoon.run_campaign(SMALL, runs=24, backend="cpu", out=tmp_path / "v", progress=False)
    assert (res.out / "runs.csv").read_bytes() == (simd.out / "runs.csv").read_bytes()
    with pytest.raises(platoon.InputError, match="cpu_kernel='sse9'"):
        platoon.run_campaign(SMALL, backend="cpu", cpu_kernel="sse9", progress=False)


def test_validate_checks_and_estimates_without_writing(tmp_path):
    v = platoon.validate(SMALL, backend="cpu", calibrate_s=0.05)
    assert v["campaign"] == "small" and v["runs"] == 8 and v["policies"] == ["paper", "none"]
    assert v["lanes"] == 8 * 3 and v["points"] == 1
    assert v["steps_per_lane"] == 10_000
    assert v["platoon_steps"] == pytest.approx(8 * 3 * 10_000)
    e = v["estimate"]
    assert e["backend"] == "cpu" and e["seconds"] > 0 and e["platoon_steps_per_s"] > 0
    assert e["includes_writing"] is False
    # a shard's slice, no estimate
    v = platoon.validate(SMALL, shard=(2, 4), estimate=False)
    assert v["runs"] == 2 and v["run_range"] == [2, 4] and v["shard"] == [2, 4]
    assert v["estimate"] is None
    # the same refusals as run_campaign, by key path for a dict
    bad = {**SMALL, "campaign": {**SMALL["campaign"], "rnus": 3}}
    with pytest.raises(platoon.InputError, match="rnus"):
        platoon.validate(bad, estimate=False)
    with pytest.raises(platoon.InputError, match="calibrate_s=100"):
        platoon.validate(SMALL, calibrate_s=100.0)
    assert not any(tmp_path.iterdir())


def test_devices_lists_the_cpu_last():
    ds = platoon.devices()
    assert ds and ds[-1]["kind"] == "cpu" and ds[-1]["threads"] >= 1
    for d in ds[:-1]:
        assert d["kind"] == "gpu" and isinstance(d["hardware"], bool)
    if BIN:
        import json

        assert json.loads(cli("devices", "--json").stdout) == ds


def test_messages_name_the_python_arguments(tmp_path):
    res = platoon.run_campaign(SMALL, runs=2, backend="cpu", out=tmp_path / "m", progress=False)
    with pytest.raises(platoon.InputError) as e:
        platoon.replay(res.out, 1000)
    assert str(e.value).startswith("run=1000:"), e.value
    with pytest.raises(platoon.InputError) as e:
        platoon.replay(res.out, 0, point=1)
    assert "point=1" in str(e.value) and "--point" not in str(e.value), e.value
    with pytest.raises(platoon.InputError) as e:
        platoon.replay(res.out, 0, policy="remove-vehicle")
    assert str(e.value).startswith("policy=remove-vehicle:"), e.value
    with pytest.raises(platoon.InputError) as e:
        platoon.run_campaign(SMALL, runs=2, backend="cpu", out=res.out, progress=False)
    assert str(e.value).startswith(f"out={res.out}:"), e.value
    (tmp_path / "file").write_text("x")
    with pytest.raises(platoon.InputError) as e:
        platoon.run_campaign(SMALL, runs=2, out=tmp_path / "file" / "o", progress=False)
    assert str(e.value).startswith("out=") and "--out" not in str(e.value), e.value
    with pytest.raises(platoon.InputError) as e:
        platoon.merge([res.out], res.out / "inside")
    assert str(e.value).startswith("out=") and "--out" not in str(e.value), e.value
    with pytest.raises(platoon.InputError) as e:
        platoon.scenario("normal", dt=-1.0)
    assert str(e.value).startswith("dt must be"), e.value
    with pytest.raises(platoon.InputError) as e:
        platoon.scenario("normal", duration=0.0005)
    assert "duration=0.0005" in str(e.value) and "--" not in str(e.value), e.value


def test_a_software_gpu_adapter_warns(tmp_path):
    soft = [d for d in platoon.devices() if d["kind"] == "gpu" and not d["hardware"]]
    hard = [d for d in platoon.devices() if d["kind"] == "gpu" and d["hardware"]]
    if not soft or hard:
        pytest.skip("needs a software adapter (lavapipe) and no hardware one")
    with pytest.warns(RuntimeWarning, match="backend=gpu: no hardware adapter"):
        platoon.run_campaign(SMALL, runs=1, backend="gpu", out=tmp_path / "g", progress=False)


def test_polars(tmp_path):
    pl = pytest.importorskip("polars")
    res = platoon.run_campaign(SMALL, runs=2, backend="cpu", out=tmp_path / "pl", progress=False)
    t = res.to_polars()
    assert t["runs"].height == 4 and t["runs"]["collision"].dtype == pl.Boolean


def test_a_bad_file_is_an_input_error_with_line_and_column(tmp_path):
    f = tmp_path / "bad.toml"
    f.write_text('[campaign]\nname = "x"\nruns = 4\nseed = 1\nduration_s = 5.0\nbogus = 3\n')
    with pytest.raises(platoon.InputError) as e:
        platoon.run_campaign(f, out=tmp_path / "o", progress=False)
    assert isinstance(e.value, ValueError)
    msg = str(e.value)
    # the CLI's message, file:line:col first
    assert msg.startswith(f"{f}:6:1"), msg
    assert not (tmp_path / "o").exists()
    r = cli("campaign", "run", f, "--out", tmp_path / "o2", check=False)
    assert r.returncode == 2 and msg in r.stderr
    # a dict's error names the key path, not a line of a text never seen
    bad = {"campaign": dict(SMALL["campaign"], runs=-1)}
    with pytest.raises(platoon.InputError, match=r"^campaign\.runs: "):
        platoon.run_campaign(bad, progress=False)
    with pytest.raises(platoon.InputError, match="cannot read"):
        platoon.run_campaign(tmp_path / "missing.toml", progress=False)


@pytest.mark.parametrize(
    "kwargs, what",
    [
        ({"runs": 0}, "runs=0"),
        ({"runs": -3}, "runs=-3"),
        ({"runs": 1.5}, "runs=1.5"),
        ({"seed": -1}, "seed=-1"),
        ({"threads": 0}, "threads=0"),
        ({"threads": 2000}, "threads=2000"),
        ({"backend": "tpu"}, "backend='tpu'"),
        ({"chunk": -1}, "chunk=-1"),
        ({"chunk": 2_000_000}, "chunk=2000000"),
        ({"resume": True}, "resume=True needs out"),
        ({"format": "xlsx"}, 'format="xlsx"'),
    ],
)
def test_bad_arguments_are_input_errors_naming_them(kwargs, what):
    with pytest.raises(platoon.InputError) as e:
        platoon.run_campaign(SMALL, progress=False, **kwargs)
    assert what in str(e.value)


@pytest.mark.parametrize("threads", [0, 1025, 5000])
@pytest.mark.parametrize("front", ["run_campaign", "search", "validate", "calibrate"])
def test_every_front_function_bounds_its_thread_count(tmp_path, front, threads):
    # the bound is the backend's (1 to 1024): none of the functions may hand a
    # pool of thousands of threads to rayon or write anything first
    out = tmp_path / "o"
    call = {
        "run_campaign": lambda: platoon.run_campaign(SMALL, out=out, threads=threads,
                                                     backend="cpu", progress=False),
        "search": lambda: platoon.search(ROOT / "tests" / "data" / "rare.toml", out=out,
                                         budget=40, threads=threads, backend="cpu",
                                         progress=False),
        "validate": lambda: platoon.validate(SMALL, threads=threads, backend="cpu",
                                             calibrate_s=0.05),
        "calibrate": lambda: platoon.calibrate(QUICK, runs=8, threads=threads),
    }[front]
    with pytest.raises(platoon.InputError) as e:
        call()
    assert f"threads={threads}" in str(e.value), str(e.value)
    assert not out.exists() and not list(tmp_path.iterdir())


def test_an_existing_out_folder_is_refused_and_left_alone(tmp_path):
    (tmp_path / "o").mkdir()
    (tmp_path / "o" / "keep").write_text("x")
    with pytest.raises(platoon.InputError, match="exists already"):
        platoon.run_campaign(SMALL, out=tmp_path / "o", progress=False)
    assert [p.name for p in (tmp_path / "o").iterdir()] == ["keep"]


def test_scenario_frame_and_summary():
    df, s = platoon.scenario("faulty", duration=3.0)
    assert len(df) > 100 and "t" in df.columns
    flags = [c for c in df.columns if c.endswith((".in_platoon", ".in_lane"))]
    assert len(flags) == 2 * 4 and all(df[c].dtype == bool for c in flags)
    assert all(str(df[c].dtype) == "float64" for c in df.columns if c not in flags)
    assert df["t"].iloc[-1] == pytest.approx(3.0, abs=0.02)
    assert s["scenario"] == "faulty" and "outcome" in s
    df32, _ = platoon.scenario("normal", duration=1.0, precision="f32", dt=0.0005)
    assert len(df32) > 10


@pytest.mark.parametrize(
    "call, exc, what",
    [
        (lambda: platoon.scenario("faulty", bogus=1), TypeError, "bogus"),
        (lambda: platoon.scenario("sideways"), platoon.InputError, "sideways"),
        (lambda: platoon.scenario("normal", precision="f16"), platoon.InputError, "precision"),
        (lambda: platoon.scenario("normal", dt=-1.0), platoon.InputError, "dt"),
        (lambda: platoon.scenario("normal", duration="long"), platoon.InputError, "duration"),
        (lambda: platoon.fsm("no_such_model"), platoon.InputError, "no_such_model"),
        (lambda: platoon.fsm(add_sensor=[3]), platoon.InputError, "add_sensor"),
    ],
)
def test_bad_options(call, exc, what):
    with pytest.raises(exc) as e:
        call()
    assert what in str(e.value)


def test_fsm_matches_the_cli():
    df = platoon.fsm()
    assert df.index.name == "relation" and df.columns.name == "component"
    assert set(df.values.ravel()) <= {0, 1}
    if BIN:
        import json

        j = json.loads(cli("fsm", "--json").stdout)
        assert list(df.index) == j["residuals"] and list(df.columns) == j["components"]
        assert df.values.T.tolist() == j["matrix"]
    more = platoon.fsm(all_relations=True)
    assert len(more) >= len(df)
    # the platoon level's link: the range rate against the two speeds (r2)
    link = platoon.fsm("robucar_link")
    assert link.loc["r2"].to_dict() == {
        c: int(c in ("D_f:v_pred", "D_f:s_rate", "D_f:v")) for c in link.columns
    }


def test_replay_equals_the_stored_row(tmp_path):
    res = platoon.run_campaign(SMALL, backend="cpu", out=tmp_path / "r", progress=False)
    df, s = platoon.replay(res.out, 3, "none")
    assert s["replay"]["matches_stored_row"] and s["replay"]["run"] == 3
    row = res.runs[(res.runs["run"] == 3) & (res.runs["policy"] == "none")].iloc[0]
    assert s["outcome"] == row["outcome"]
    assert len(df) > 10
    with pytest.raises(platoon.InputError):
        platoon.replay(res.out, 99)


def test_parquet_output_gives_the_csv_rows_typed(tmp_path):
    both = platoon.run_campaign(
        SMALL, backend="cpu", out=tmp_path / "b", progress=False, format="both"
    )
    pq = platoon.run_campaign(
        SMALL, backend="cpu", out=tmp_path / "p", progress=False, format="parquet"
    )
    assert not (pq.out / "runs.csv").exists() and (pq.out / "runs.parquet").exists()
    a, b = both.runs, pq.runs
    assert len(a) == len(b) == 8 * 2
    assert list(a["run"]) == list(b["run"])
    assert list(a["outcome"].astype(str)) == list(b["outcome"].astype(str))
    assert a["progress_ratio"].tolist() == b["progress_ratio"].tolist()
    assert b["collision"].dtype == bool
    # the per-fault delays are a list column in Parquet
    assert all(len(d) == n for d, n in zip(b["fault_delays_s"], b["faults_injected"]))
    assert len(pq.faults) == len(both.faults)


def test_a_sweep_has_points_and_replays_by_point(tmp_path):
    sw = dict(SMALL, sweep={"fdi.r1": [0.5, 1.0]})
    res = platoon.run_campaign(sw, backend="cpu", out=tmp_path / "s", progress=False)
    assert list(res.points["point"]) == [0, 1]
    assert res.points["fdi.r1"].tolist() == [0.5, 1.0]
    runs = res.runs
    assert list(runs.columns)[0] == "point" and len(runs) == 8 * 2 * 2
    assert sorted(set(runs["point"])) == [0, 1]
    df, s = platoon.replay(res.out, 2, "none", point=1)
    assert s["replay"]["matches_stored_row"]
    row = runs[(runs["point"] == 1) & (runs["run"] == 2) & (runs["policy"] == "none")].iloc[0]
    assert s["outcome"] == row["outcome"]
    with pytest.raises(platoon.InputError, match="point"):
        platoon.replay(res.out, 2, "none")
    plain = platoon.run_campaign(SMALL, backend="cpu", out=tmp_path / "q", progress=False)
    assert plain.points is None and plain.roc is None
    with pytest.raises(platoon.InputError, match="point"):
        platoon.replay(plain.out, 2, "none", point=0)


def test_a_roc_campaign_has_its_roc_table(tmp_path):
    c = {k: dict(v) if isinstance(v, dict) else v for k, v in SMALL.items()}
    c["fdi"] = dict(SMALL["fdi"], roc={"levels": 4, "from": 0.5, "to": 2.0})
    res = platoon.run_campaign(c, backend="cpu", out=tmp_path / "r", progress=False)
    roc = res.roc
    assert set(roc["policy"]) == {"paper", "none"}
    assert 1.0 in set(roc["scale"])
    unit = roc[(roc["scale"] == 1.0) & (roc["component"] == "all")]
    assert len(unit) == 2
    runs = res.runs
    for _, row in unit.iterrows():
        # the scale-1 level is the acting diagnoser: its false alarms are runs.csv's
        acting = runs[runs["policy"] == row["policy"]]["false_alarm"].sum()
        assert row["false_alarm_runs"] == acting


def test_calibrate_equals_the_cli(tmp_path):
    f = tmp_path / "c.toml"
    f.write_text(platoon._platoon.toml_of_json(__import__("json").dumps(SMALL)))
    j = platoon.calibrate(f, false_alarm_rate=0.3, confidence=0.9, runs=12)
    assert j["runs"] == 12 and j["r1"] > 0 and "detection" in j
    if BIN:
        import json

        r = cli("campaign", "calibrate", f, "--false-alarm-rate", "0.3", "--confidence", "0.9",
                "--runs", "12", "--json")
        assert json.loads(r.stdout) == j
    with pytest.raises(platoon.InputError, match="false_alarm_rate"):
        platoon.calibrate(f, false_alarm_rate=1.5)
    with pytest.raises(platoon.InputError, match="too few runs"):
        platoon.calibrate(f, false_alarm_rate=0.001, runs=5)


def test_the_gil_is_released_while_the_engine_runs(tmp_path):
    count = [0]
    stop = threading.Event()

    def spin():
        while not stop.is_set():
            count[0] += 1
            time.sleep(0.001)

    t = threading.Thread(target=spin)
    t.start()
    try:
        started = time.monotonic()
        seen = []

        def progress(d, tot, r):
            seen.append(count[0])

        # campaigns until at least a second of engine time, however fast
        # the build: a release wheel runs one of these in a fraction of it
        i = 0
        while time.monotonic() - started < 1.0 and i < 200:
            platoon.run_campaign(
                SMALL,
                runs=16,
                chunk=4,
                backend="cpu",
                threads=1,
                out=tmp_path / f"g{i}",
                progress=progress,
            )
            i += 1
        elapsed = time.monotonic() - started
    finally:
        stop.set()
        t.join()
    # the other thread ran all along (about one increment per ms), not only
    # in the moments the waiting thread held the GIL to call progress()
    assert elapsed >= 1.0, (elapsed, i)
    assert count[0] >= 0.25 * elapsed * 1000, (count[0], elapsed, seen)


INTERRUPTED = textwrap.dedent(
    """
    import sys, platoon
    seen = []
    def progress(d, t, r):
        print(f"chunk {d}", flush=True)
    try:
        platoon.run_campaign(sys.argv[1], runs=int(sys.argv[3]), backend="cpu", threads=1,
                             out=sys.argv[2], chunk=2, progress=progress)
    except KeyboardInterrupt as e:
        print("KeyboardInterrupt", e, flush=True)
        sys.exit(42)
    print("finished", flush=True)
    """
)


def test_ctrl_c_raises_keyboard_interrupt_and_resume_completes(tmp_path):
    f = tmp_path / "k.toml"
    f.write_text(platoon._platoon.toml_of_json(__import__("json").dumps(SMALL)))
    runs = 40
    out = tmp_path / "k"
    p = subprocess.Popen(
        [sys.executable, "-c", INTERRUPTED, str(f), str(out), str(runs)],
        stdout=subprocess.PIPE,
        text=True,
    )
    lines = []
    # wait for the first computed chunk, then Ctrl-C
    for line in p.stdout:
        lines.append(line.strip())
        if line.startswith("chunk ") and line.strip() != "chunk 0":
            break
    p.send_signal(signal.SIGINT)
    rest, _ = p.communicate(timeout=120)
    lines += rest.split("\n")
    assert p.returncode == 42, lines
    assert any(l.startswith("KeyboardInterrupt") for l in lines), lines
    assert not out.exists()
    staging = tmp_path / ".k.partial"
    chunks = sorted((staging / "chunks").glob("*.runs.csv"))
    assert 1 <= len(chunks) < runs // 2, chunks
    res = platoon.run_campaign(f, runs=runs, backend="cpu", out=out, chunk=2, resume=True, progress=False)
    ref = platoon.run_campaign(f, runs=runs, backend="cpu", out=tmp_path / "ref", progress=False)
    assert (res.out / "runs.csv").read_bytes() == (ref.out / "runs.csv").read_bytes()
    assert (res.out / "faults.csv").read_bytes() == (ref.out / "faults.csv").read_bytes()
    # a finished folder of the same campaign is returned as it is
    again = platoon.run_campaign(f, runs=runs, backend="cpu", out=out, resume=True, progress=False)
    assert (again.out / "runs.csv").read_bytes() == (ref.out / "runs.csv").read_bytes()


def test_compare_policies_example_runs(tmp_path):
    pytest.importorskip("matplotlib")
    png = tmp_path / "cmp.png"
    r = subprocess.run(
        [sys.executable, str(ROOT / "examples" / "python" / "compare_policies.py"),
         "--campaign", str(ROOT / "campaigns" / "quick.toml"), "--runs", "4", "--png", str(png)],
        capture_output=True, text=True,
    )
    assert r.returncode == 0, r.stderr
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "paper" in r.stdout


def test_a_campaign_whose_twins_fail_raises_a_twin_warning(tmp_path):
    with pytest.warns(platoon.TwinWarning, match="cause: lane departure"):
        res = platoon.run_campaign(
            ROOT / "tests" / "data" / "twins_fail.toml",
            backend="cpu",
            out=tmp_path / "t",
            progress=False,
        )
    assert len(res.warnings) == 1 and "[control] lateral = true" in res.warnings[0]
    runs = res.runs
    assert "failed" in set(runs["twin_outcome"].astype(str))
    twins = res.summary_json["twins"]
    assert (res.attributable["n"] == twins["nominal"]).all()


def _same(a, b):
    """Cell equality with NaN equal to NaN, lists elementwise."""
    import math

    if isinstance(a, list) or isinstance(b, list):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b))
    if isinstance(a, float) and isinstance(b, float):
        return (math.isnan(a) and math.isnan(b)) or a == b
    return a == b


def test_one_schema_from_csv_parquet_pandas_and_polars(tmp_path):
    """The frames have one schema whatever the file they come from, and
    polars the same; categories are fixed by the model and the file."""
    import pandas as pd

    cfg = dict(SMALL)
    cfg["campaign"] = dict(SMALL["campaign"], policies=["none", "paper"])
    both = platoon.run_campaign(cfg, backend="cpu", out=tmp_path / "b", progress=False, format="both")
    pq = platoon.run_campaign(cfg, backend="cpu", out=tmp_path / "p", progress=False, format="parquet")
    for name in ("runs", "faults"):
        a, b = getattr(both, name), getattr(pq, name)
        assert dict(a.dtypes.astype(str)) == dict(b.dtypes.astype(str)), name
        for c in a.columns:
            if str(a[c].dtype) == "category":
                assert list(a[c].cat.categories) == list(b[c].cat.categories), c
            assert all(_same(x, y) for x, y in zip(a[c].tolist(), b[c].tolist())), c
        assert a.attrs["units"] == b.attrs["units"] and set(a.attrs["units"]) == set(a.columns)
    runs = both.runs
    # every outcome class, whatever the rows; policies in the file's order
    assert list(runs["outcome"].cat.categories) == list(platoon.OUTCOMES)
    assert list(runs["twin_outcome"].cat.categories) == list(platoon.OUTCOMES)
    assert list(runs["policy"].cat.categories) == ["none", "paper"]
    assert list(both.summary["policy"].cat.categories) == ["none", "paper"]
    assert list(runs.groupby("policy", observed=True).size().index) == ["none", "paper"]
    assert list(both.faults["component"].cat.categories) == list(platoon.COMPONENTS)
    # signed counts: a difference of counts does not wrap, from either file
    for r in (runs, pq.runs):
        d = r["faults_detected"] - r["faults_injected"]
        assert str(d.dtype) == "int64" and d.max() <= 0 and d.min() >= -8
    # the delays are lists of floats from either file (NaN: not detected)
    assert all(isinstance(v, list) for v in runs["fault_delays_s"])
    assert all(len(v) == n for v, n in zip(runs["fault_delays_s"], runs["faults_injected"]))
    # concatenating two results keeps the categories
    cat = pd.concat([both.runs, pq.runs])
    assert str(cat["policy"].dtype) == "category" and str(cat["outcome"].dtype) == "category"
    # units from the CSV path equal the Parquet files' own metadata
    import json
    import pyarrow.parquet as papq

    meta = papq.read_schema(pq.out / "runs.parquet").metadata
    assert json.loads(meta[b"platoon.units"]) == runs.attrs["units"]
    pl = pytest.importorskip("polars")
    ta, tb = both.to_polars(), pq.to_polars()
    for name in ("runs", "faults", "summary"):
        assert ta[name].schema == tb[name].schema, name
    assert ta["runs"].schema["fault_delays_s"] == pl.List(pl.Float64)
    assert ta["runs"].schema["policy"] == pl.Categorical or str(ta["runs"].schema["policy"]).startswith("Categorical")


def test_numpy_numbers_and_bad_dict_values(tmp_path):
    np = pytest.importorskip("numpy")
    cfg = dict(SMALL)
    cfg["campaign"] = dict(SMALL["campaign"], runs=np.int64(2), seed=np.int32(7))
    cfg["faults"] = dict(SMALL["faults"], onset_s=np.array([2.0, 6.0]))
    res = platoon.run_campaign(cfg, runs=np.int64(2), seed=np.uint8(7), backend="cpu",
                               out=tmp_path / "n", progress=False)
    ref = platoon.run_campaign(SMALL, runs=2, backend="cpu", out=tmp_path / "r", progress=False)
    assert (res.out / "runs.csv").read_bytes() == (ref.out / "runs.csv").read_bytes()
    with pytest.raises(platoon.InputError, match=r"^campaign\.runs = None: "):
        platoon.run_campaign({"campaign": dict(SMALL["campaign"], runs=None)}, progress=False)
    with pytest.raises(platoon.InputError, match=r"^campaign\.rnus: .*unknown field"):
        platoon.run_campaign({"campaign": dict(SMALL["campaign"], rnus=3)}, progress=False)
    with pytest.raises(platoon.InputError, match=r"^campaign\.runs: .*"):
        platoon.run_campaign({"campaign": dict(SMALL["campaign"], runs="16")}, progress=False)
    assert platoon.InputError.__module__ == "platoon"
    assert platoon.PlatoonError.__module__ == "platoon"


def test_a_replayed_row_is_typed_and_a_result_shows_in_a_notebook(tmp_path):
    res = platoon.run_campaign(SMALL, backend="cpu", out=tmp_path / "t", progress=False)
    _, s = platoon.replay(res.out, 1, "paper")
    row = s["replay"]["runs_csv_row"]
    assert isinstance(row["run"], int) and row["run"] == 1
    assert isinstance(row["collision"], bool) and isinstance(row["progress_ratio"], float)
    assert isinstance(row["fault_delays_s"], list)
    stored = res.runs[(res.runs["run"] == 1) & (res.runs["policy"] == "paper")].iloc[0]
    assert row["faults_injected"] == stored["faults_injected"]
    assert _same(row["fault_delays_s"], stored["fault_delays_s"])
    html = res._repr_html_()
    for p in ("paper", "none"):
        assert f"<td>{p}</td>" in html
    assert "[95 % CI]" in html and "attributable" in html


def test_shards_run_from_python_merge_into_the_unsharded_result(tmp_path):
    ref = platoon.run_campaign(SMALL, backend="cpu", out=tmp_path / "all", progress=False)
    parts = [
        platoon.run_campaign(SMALL, backend="cpu", out=tmp_path / f"s{k}", progress=False,
                             shard=(k, 3)).out
        for k in (1, 2, 3)
    ]
    assert sum(len(platoon.CampaignResult(p).runs) for p in parts) == len(ref.runs)
    m = platoon.merge(parts, tmp_path / "m")
    for f in ("runs.csv", "faults.csv", "summary.csv"):
        assert (m.out / f).read_bytes() == (ref.out / f).read_bytes(), f
    with pytest.raises(platoon.InputError, match="shard"):
        platoon.run_campaign(SMALL, progress=False, shard=(4, 3))
    with pytest.raises(platoon.InputError):
        platoon.merge(parts[:2], tmp_path / "m2")


def test_annotations_read_plainly_and_type_check():
    import inspect

    import re
    import typing

    # help() shows each annotation as written, not a quoted string inside
    # another (only a Literal's values are quoted), and every one resolves
    for f in (platoon.run_campaign, platoon.validate, platoon.scenario, platoon.fsm,
              platoon.replay, platoon.merge, platoon.calibrate, platoon.devices,
              platoon.search):
        for name, a in f.__annotations__.items():
            plain = re.sub(r"Literal\[[^\]]*\]", "Literal[...]", str(a))
            assert "'" not in plain and '"' not in plain, (f, name, a)
        typing.get_type_hints(f, localns={"pandas": pytest.importorskip("pandas")})
    for name in ("runs", "faults", "summary", "points", "roc", "detectability",
                 "attributable", "attributable_paired"):
        ann = inspect.signature(getattr(platoon.CampaignResult, name).fget).return_annotation
        assert "DataFrame" in str(ann), (name, ann)
    mypy = pytest.importorskip("mypy.api")
    snippet = textwrap.dedent(
        """
        import platoon
        res = platoon.run_campaign("x.toml")
        reveal_type(res.runs)
        reveal_type(platoon.scenario("normal")[0])
        reveal_type(platoon.fsm())
        reveal_type(platoon.search("x.toml").found)
        platoon.run_campaign("x.toml", backend="cuda")
        """
    )
    out, err, code = mypy.run(["--no-incremental", "--cache-dir=/dev/null", "-c", snippet])
    revealed = [l for l in out.splitlines() if "Revealed type" in l]
    assert len(revealed) == 4, out + err
    for l in revealed:
        assert "pandas.core.frame.DataFrame" in l, out
    # backend is a Literal: "cuda" does not type-check
    assert 'Argument "backend"' in out and "cuda" in out, out


def test_a_rare_campaign_gives_its_estimates_as_frames(tmp_path):
    res = platoon.run_campaign(ROOT / "tests" / "data" / "rare.toml", backend="cpu",
                               out=tmp_path / "r", progress=False)
    rare = res.rare
    assert list(rare["policy"].astype(str)) == ["paper", "none"]
    assert str(rare["policy"].dtype) == "category"
    for c in ("estimate", "std_error", "ci_low", "ci_high", "ess"):
        assert rare[c].dtype == "float64", c
    rows = res.rare_runs
    assert rows["event"].dtype == bool
    # the estimate is the mean weighted indicator of the final runs
    for p in ("paper", "none"):
        mine = rows[rows["policy"] == p]
        est = (mine["event"] * mine["weight"]).mean()
        got = rare[rare["policy"] == p]["estimate"].iloc[0]
        assert abs(est - got) <= 1e-9 * max(got, 1e-300), (p, est, got)
    # in shards (each its slice of max_runs, no early stop), merged
    parts = [platoon.run_campaign(ROOT / "tests" / "data" / "rare.toml", backend="cpu",
                                  out=tmp_path / f"s{k}", shard=(k, 2), progress=False)
             for k in (1, 2)]
    assert [len(p.rare_runs) for p in parts] == [300, 300]
    merged = platoon.merge([p.out for p in parts], tmp_path / "m")
    assert len(merged.rare_runs) == 600 and merged.summary_json["rare"]["adaptations"] == 2
    # a final run replays to its rare_runs.csv row, from the merged folder
    _, rs = platoon.replay(merged.out, 170, "none")
    assert rs["replay"]["matches_stored_row"] and rs["replay"]["stored_file"] == "rare_runs.csv"
    mr = merged.rare
    for p in ("paper", "none"):
        mine = merged.rare_runs[merged.rare_runs["policy"] == p]
        est = (mine["event"] * mine["weight"]).mean()
        got = mr[mr["policy"] == p]["estimate"].iloc[0]
        assert abs(est - got) <= 1e-9 * max(got, 1e-300), (p, est, got)
    # a notebook shows the estimates
    view = res._repr_html_()
    assert "importance sampling" in view and "paper" in view and "none" in view
    # a plain campaign has none
    plain = platoon.run_campaign(SMALL, runs=2, backend="cpu", out=tmp_path / "p", progress=False)
    assert plain.rare is None and plain.rare_runs is None


def test_search_equals_the_cli_and_its_found_runs_replay(tmp_path):
    rare = ROOT / "tests" / "data" / "rare.toml"
    seen = []
    res = platoon.search(rare, out=tmp_path / "s", budget=120, top=3, backend="cpu",
                         progress=lambda done, total: seen.append((done, total)))
    assert seen and seen[-1][0] == seen[-1][1] > 0, seen
    found = res.found
    assert set(found["method"].astype(str)) == {"cross_entropy", "random"}
    assert found["event"].dtype == bool and found["score"].dtype == "float64"
    assert (found.groupby("method", observed=True)["rank"].max() <= 3).all()
    # the most severe first within each method (NaN: diverged, the most severe)
    for _, g in found.groupby("method", observed=True):
        s = g.sort_values("rank")["score"].fillna(float("-inf")).tolist()
        assert s == sorted(s), s
    # the found runs' rows, typed as a campaign's
    assert str(res.runs["run"].dtype) == "int64" and set(res.runs["run"]) >= set(found["run"])
    ff = res.first_failure
    assert set(ff) == {"cross_entropy", "random"}
    # the CLI gives the same search.csv
    exe = os.environ.get("PLATOON_BIN")
    if exe:
        subprocess.run([exe, "campaign", "search", str(rare), "--budget", "120", "--top", "3",
                        "--backend", "cpu", "--out", str(tmp_path / "cli"), "-q"],
                       check=True, capture_output=True)
        assert (tmp_path / "cli" / "search.csv").read_bytes() == (res.out / "search.csv").read_bytes()
    # a found run replays to its row
    top = found[found["method"] == "cross_entropy"].iloc[0]
    _, s = platoon.replay(res.out, int(top["run"]), str(top["policy"]))
    assert s["replay"]["matches_stored_row"]
    assert "worst-case search" in res._repr_html_()
    # bad arguments are named as Python spells them
    with pytest.raises(platoon.InputError, match="event=sideways"):
        platoon.search(rare, out=tmp_path / "b", event="sideways", progress=False)
    with pytest.raises(platoon.InputError, match="budget=0"):
        platoon.search(rare, out=tmp_path / "b", budget=0, progress=False)
    with pytest.raises(platoon.InputError, match="exists already"):
        platoon.search(rare, out=res.out, budget=10, progress=False)
    assert not (tmp_path / "b").exists()
