"""Monte Carlo fault campaigns over bond-graph models of vehicle platoons.

``platoon`` is the Python face of the ``platoon`` Rust engine: the same
campaign files, the same engine and the same output files as the
``platoon`` command line, with the results as pandas DataFrames.

>>> import platoon
>>> res = platoon.run_campaign("campaigns/quick.toml", runs=8, backend="cpu")
>>> res.summary_json["policies"]["paper"]["success"]["rate"]  # doctest: +SKIP

Functions: :func:`run_campaign`, :func:`scenario`, :func:`fsm`,
:func:`calibrate`, :func:`replay`. Exceptions: :class:`InputError` (what the
CLI exits with code 2 on), :class:`PlatoonError` (anything else); Ctrl-C
raises ``KeyboardInterrupt``. Warnings: :class:`TwinWarning` (a campaign
whose fault-free twins fail). Reference: docs/python.md.
"""

from __future__ import annotations

import io
import json
import os
import sys
import tempfile
import time
import warnings as _warnings
from pathlib import Path
from typing import Any, Callable, Dict, Iterable, Mapping, Optional, Tuple, Union

from . import _platoon
from ._platoon import InputError, PlatoonError

__all__ = [
    "CampaignResult",
    "InputError",
    "PlatoonError",
    "TwinWarning",
    "calibrate",
    "fsm",
    "replay",
    "run_campaign",
    "scenario",
    "__version__",
]

__version__: str = _platoon.__version__

#: Column dtypes of ``runs.csv`` (docs/interface.md); float columns read an
#: empty cell as NaN, string columns as "".
RUNS_DTYPES: Dict[str, str] = {
    "run": "int64",
    "policy": "category",
    "outcome": "category",
    "collision": "bool",
    "lane_departure": "bool",
    "progress_ratio": "float64",
    "vehicles_removed": "int64",
    "faults_injected": "int64",
    "faults_detected": "int64",
    "first_detection_delay_s": "float64",
    "false_alarm": "bool",
    "wheels_freed": "int64",
    "cases": "str",
    "min_gap_m": "float64",
    "max_abs_y_m": "float64",
    "fault_delays_s": "str",
    "twin_outcome": "category",
    "twin_failure": "str",
}


class TwinWarning(UserWarning):
    """A campaign whose fault-free twins fail (more than
    ``summary_json["twins"]["warn_above"]`` of them): its failures are then
    largely not the faults'. The message names the cause and what to change
    (the CLI prints the same on stderr)."""

#: Column dtypes of ``faults.csv``.
FAULTS_DTYPES: Dict[str, str] = {
    "run": "int64",
    "vehicle": "int64",
    "wheel": "int64",
    "component": "category",
    "profile": "category",
    "magnitude": "float64",
    "onset_s": "float64",
    "sensor_mode": "str",
    "ramp_s": "float64",
    "period_s": "float64",
    "duty": "float64",
}

#: Column dtypes of ``summary.csv``.
SUMMARY_DTYPES: Dict[str, str] = {
    "policy": "str",
    "metric": "str",
    "estimate": "float64",
    "ci_low": "float64",
    "ci_high": "float64",
    "n": "Int64",
}


def _read_csv(source: Any, dtypes: Mapping[str, str]):
    """A CSV the engine wrote, with the given dtypes (empty float cells: NaN)."""
    import pandas as pd

    floats = [c for c, t in dtypes.items() if t.startswith("float") or t == "Int64"]
    bools = [c for c, t in dtypes.items() if t == "bool"]
    read_as = {c: ("str" if t in ("str", "category") else t) for c, t in dtypes.items()}
    for c in bools:
        read_as[c] = "int8"
    df = pd.read_csv(
        source,
        dtype=read_as,
        keep_default_na=False,
        na_values={c: [""] for c in floats},
    )
    for c in bools:
        df[c] = df[c].astype("bool")
    for c, t in dtypes.items():
        if t == "category":
            df[c] = df[c].astype("category")
    return df


def _bytes_frame(csv: bytes):
    """A time series (timeseries.csv bytes): every column float64."""
    import pandas as pd

    return pd.read_csv(io.BytesIO(csv), dtype="float64")


class CampaignResult:
    """The result of :func:`run_campaign`: a finished output folder.

    Attributes
    ----------
    out : pathlib.Path
        The output folder (the same files as ``platoon campaign run``:
        runs.csv, faults.csv, summary.csv, summary.json, report.html, ...).
    runs : pandas.DataFrame
        ``runs.csv``: one row per run and policy (dtypes: ``RUNS_DTYPES``).
    faults : pandas.DataFrame
        ``faults.csv``: one row per injected fault (``FAULTS_DTYPES``).
    summary : pandas.DataFrame
        ``summary.csv``: ``policy, metric, estimate, ci_low, ci_high, n``.
    summary_json : dict
        ``summary.json`` as a dict.
    detectability : pandas.DataFrame or None
        Per injected component, whether the campaign's profile and
        thresholds can reveal it (``summary.json``'s ``detectability``).
    attributable : pandas.DataFrame
        per policy, the failures caused by the faults (the run failed, its
        fault-free twin did not): ``policy, k, n, rate, ci_low, ci_high,
        failed_with_twin`` (``n``: runs not diverged whose twin is nominal).
    attributable_paired : pandas.DataFrame
        per pair of policies, ``policy`` minus ``other`` on that rate over
        the runs whose twin is nominal and neither diverged: ``policy,
        other, n, a_only, b_only, difference, ci_low, ci_high, mcnemar_p``.
    warnings : list of str
        ``summary.json``'s ``warnings`` (each also raised as a
        :class:`TwinWarning` by :func:`run_campaign`).

    The frames are read from the files on first use and kept. When
    :func:`run_campaign` was given ``out=None`` the folder is a temporary
    directory that lives as long as this object (copy it away, or pass
    ``out``, to keep it).
    """

    def __init__(self, out: Path, keep_alive: Any = None) -> None:
        self.out: Path = Path(out)
        self._keep_alive = keep_alive
        self._cache: Dict[str, Any] = {}

    def _frame(self, name: str, dtypes: Mapping[str, str]):
        if name not in self._cache:
            path = self.out / name
            parquet = path.with_suffix(".parquet")
            if not path.exists() and parquet.exists():
                # an output written with format="parquet": typed already
                import pandas as pd

                self._cache[name] = pd.read_parquet(parquet)
            else:
                self._cache[name] = _read_csv(path, dtypes)
        return self._cache[name]

    @property
    def runs(self):
        """``runs.csv`` as a pandas DataFrame."""
        return self._frame("runs.csv", RUNS_DTYPES)

    @property
    def faults(self):
        """``faults.csv`` as a pandas DataFrame."""
        return self._frame("faults.csv", FAULTS_DTYPES)

    @property
    def summary(self):
        """``summary.csv`` as a pandas DataFrame."""
        return self._frame("summary.csv", SUMMARY_DTYPES)

    @property
    def points(self):
        """A sweep's ``points.csv`` (the point index and each swept value)
        as a pandas DataFrame; None for a campaign without a ``[sweep]``."""
        path = self.out / "points.csv"
        if not path.exists():
            return None
        if "points.csv" not in self._cache:
            import pandas as pd

            self._cache["points.csv"] = pd.read_csv(path)
        return self._cache["points.csv"]

    @property
    def roc(self):
        """``roc.csv`` (the threshold ROC of a campaign with ``[fdi] roc``:
        per policy, level and component) as a pandas DataFrame; None
        without a ROC."""
        path = self.out / "roc.csv"
        if not path.exists():
            return None
        if "roc.csv" not in self._cache:
            import pandas as pd

            self._cache["roc.csv"] = pd.read_csv(path)
        return self._cache["roc.csv"]

    @property
    def detectability(self):
        """What the campaign's own profile and thresholds can reveal of each
        injected component (``summary.json``'s ``detectability``) as a pandas
        DataFrame, one row per component: ``component, peak_ratio,
        fault_free_ratio, revealed, verdict, revealed_cases, cases``
        (``revealed``: ``peak_ratio > 1``, some simulated fault of the
        component detected, noise-free; ``verdict``: ``yes`` at every
        simulated onset, ``partly``, or ``no``); None for a campaign
        without faults."""
        block = self.summary_json.get("detectability")
        if block is None:
            return None
        import pandas as pd

        rows = [
            {
                "component": c,
                "peak_ratio": e["peak_ratio"],
                "fault_free_ratio": e["fault_free_ratio"],
                "revealed": e["revealed"],
                "verdict": e["verdict"],
                "revealed_cases": e["revealed_cases"],
                "cases": len(e["cases"]),
            }
            for c, e in block["components"].items()
        ]
        return pd.DataFrame(
            rows,
            columns=[
                "component",
                "peak_ratio",
                "fault_free_ratio",
                "revealed",
                "verdict",
                "revealed_cases",
                "cases",
            ],
        ).astype({"peak_ratio": "float64", "fault_free_ratio": "float64", "revealed": bool})

    @property
    def summary_json(self) -> Dict[str, Any]:
        """``summary.json`` as a dict."""
        if "summary.json" not in self._cache:
            self._cache["summary.json"] = json.loads(
                (self.out / "summary.json").read_text(encoding="utf-8")
            )
        return self._cache["summary.json"]

    @property
    def warnings(self) -> list:
        """``summary.json``'s ``warnings``: empty unless the campaign's
        fault-free twins fail (see :class:`TwinWarning`)."""
        return list(self.summary_json.get("warnings", []))

    def _policies_json(self) -> Dict[str, Any]:
        sj = self.summary_json
        if "policies" in sj:
            return sj["policies"]
        # a sweep: point 0, as the report's tables
        return sj["points"][0]["policies"]

    def _policies_in_file_order(self):
        """``(policy, summary block)`` in the campaign file's order (the
        order of the runs frame), not the JSON object's."""
        blocks = self._policies_json()
        order = list(dict.fromkeys(self.runs["policy"].astype(str)))
        order += [p for p in blocks if p not in order]
        return [(p, blocks[p]) for p in order if p in blocks]

    @property
    def attributable(self):
        """Failures caused by the faults, per policy, as a pandas DataFrame
        (columns ``policy, k, n, rate, ci_low, ci_high, failed_with_twin``;
        of a sweep: point 0)."""
        if "attributable" not in self._cache:
            import pandas as pd

            rows = [
                {
                    "policy": p,
                    **{k: s["attributable_failure"][k] for k in ("k", "n", "rate", "ci_low", "ci_high")},
                    "failed_with_twin": s["failed_with_twin"],
                }
                for p, s in self._policies_in_file_order()
            ]
            df = pd.DataFrame(
                rows,
                columns=["policy", "k", "n", "rate", "ci_low", "ci_high", "failed_with_twin"],
            )
            self._cache["attributable"] = df.astype(
                {
                    "policy": "str",
                    "k": "int64",
                    "n": "int64",
                    "rate": "float64",
                    "ci_low": "float64",
                    "ci_high": "float64",
                    "failed_with_twin": "int64",
                }
            )
        return self._cache["attributable"]

    @property
    def attributable_paired(self):
        """Paired differences of the attributable failure rate, ``policy``
        minus ``other`` on common runs, as a pandas DataFrame (columns
        ``policy, other, n, a_only, b_only, difference, ci_low, ci_high,
        mcnemar_p``; of a sweep: point 0)."""
        if "attributable_paired" not in self._cache:
            import pandas as pd

            cols = ["n", "a_only", "b_only", "difference", "ci_low", "ci_high", "mcnemar_p"]
            rows = [
                {"policy": p, "other": o, **{k: d[k] for k in cols}}
                for p, s in self._policies_in_file_order()
                for o, d in s["attributable_vs"].items()
            ]
            df = pd.DataFrame(rows, columns=["policy", "other"] + cols)
            self._cache["attributable_paired"] = df.astype(
                {
                    "policy": "str",
                    "other": "str",
                    "n": "int64",
                    "a_only": "int64",
                    "b_only": "int64",
                    "difference": "float64",
                    "ci_low": "float64",
                    "ci_high": "float64",
                    "mcnemar_p": "float64",
                }
            )
        return self._cache["attributable_paired"]

    def to_polars(self) -> Dict[str, Any]:
        """The three tables as polars DataFrames: ``{"runs", "faults", "summary"}``.

        Raises ImportError (saying how to install it) when polars is missing.
        """
        try:
            import polars as pl
        except ImportError as e:
            raise ImportError(
                "CampaignResult.to_polars() needs polars: pip install polars "
                "(or pip install 'platoon[polars]')"
            ) from e
        return {
            "runs": pl.from_pandas(self.runs),
            "faults": pl.from_pandas(self.faults),
            "summary": pl.from_pandas(self.summary),
        }

    def __repr__(self) -> str:
        return f"CampaignResult(out={str(self.out)!r})"


class _StderrProgress:
    """A one-line progress display on stderr (redrawn in place on a terminal)."""

    def __init__(self) -> None:
        self.start = time.monotonic()
        self.last = 0.0
        self.tty = sys.stderr.isatty()

    def __call__(self, done: int, total: int, resumed: int) -> None:
        now = time.monotonic()
        if done < total and now - self.last < (0.2 if self.tty else 5.0):
            return
        self.last = now
        el = max(now - self.start, 1e-9)
        rate = (done - resumed) / el
        eta = (total - done) / rate if rate > 0 else float("nan")
        width = 30
        fill = int(width * done / total) if total else width
        line = (
            f"[{'#' * fill}{'.' * (width - fill)}] {done}/{total} runs "
            f"{rate:.1f} runs/s ETA {eta:.0f} s"
        )
        if self.tty:
            sys.stderr.write("\r" + line + ("\n" if done >= total else ""))
        else:
            sys.stderr.write(line + "\n")
        sys.stderr.flush()


def _check_int(name: str, v: Optional[int], lo: int) -> Optional[int]:
    if v is None:
        return None
    if isinstance(v, bool) or not isinstance(v, int):
        raise InputError(f"{name}={v!r}: expected a whole number")
    if v < lo:
        raise InputError(f"{name}={v}: expected a whole number >= {lo}")
    return v


def run_campaign(
    path_or_dict: Union[str, "os.PathLike[str]", Mapping[str, Any]],
    *,
    runs: Optional[int] = None,
    seed: Optional[int] = None,
    backend: str = "auto",
    threads: Optional[int] = None,
    out: Union[str, "os.PathLike[str]", None] = None,
    progress: Union[bool, Callable[[int, int, int], Any]] = True,
    resume: bool = False,
    chunk: Optional[int] = None,
    format: str = "csv",
) -> CampaignResult:
    """Runs a Monte Carlo fault campaign, as ``platoon campaign run`` does.

    Parameters
    ----------
    path_or_dict
        A campaign file (TOML, docs/campaigns.md), or a dict of the same
        tables (``{"campaign": {"name": ..., "runs": ...}, "faults": ...}``),
        which is written as TOML (stored as the output's campaign.toml;
        messages name it ``<dict>``).
    runs, seed
        Override the file's run count and seed (``--runs``, ``--seed``).
    backend
        ``"auto"`` (a hardware GPU, else the CPU), ``"cpu"`` or ``"gpu"``.
    threads
        CPU threads, 1 to 1024 (default: all).
    out
        The output folder, which must not exist (unless ``resume``). None:
        a new temporary directory, removed when the result is garbage
        collected.
    progress
        True: a progress line on stderr; False: none; a callable:
        ``progress(done, total, resumed)`` after each chunk.
    resume
        Continue an interrupted run into the same ``out`` from its complete
        chunks (``--resume``); a finished ``out`` of the same campaign is
        returned as it is.
    chunk
        Runs per chunk (``--chunk``; default: the backend's choice).
    format
        ``"csv"`` (default), ``"parquet"`` (runs.parquet and faults.parquet
        instead of the CSVs) or ``"both"`` (``--format``); the frames are
        read from whichever the output has.

    Returns
    -------
    CampaignResult

    Raises
    ------
    InputError
        A bad campaign file (the message has its file:line:col) or argument.
    PlatoonError
        Any other failure.
    KeyboardInterrupt
        Ctrl-C (SIGINT): the engine stops at its next chunk boundary; the
        complete chunks stay in ``out``'s staging folder for ``resume=True``.

    The GIL is released while the engine runs.
    """
    runs = _check_int("runs", runs, 1)
    seed = _check_int("seed", seed, 0)
    threads = _check_int("threads", threads, 1)
    chunk = _check_int("chunk", chunk, 0)
    if chunk is not None and chunk > 1_000_000:
        raise InputError(f"chunk={chunk}: expected 0 to 1000000 runs per chunk")
    if backend not in ("auto", "cpu", "gpu"):
        raise InputError(f"backend={backend!r}: expected 'auto', 'cpu' or 'gpu'")
    if isinstance(path_or_dict, Mapping):
        text: Optional[bytes] = _platoon.toml_of_json(json.dumps(path_or_dict)).encode()
        source = "<dict>"
    elif isinstance(path_or_dict, (str, os.PathLike)):
        text = None
        source = os.fspath(path_or_dict)
    else:
        raise TypeError(
            f"run_campaign: expected a path or a dict, got {type(path_or_dict).__name__}"
        )
    keep_alive = None
    if out is None:
        if resume:
            raise InputError("resume=True needs out (the folder of the interrupted run)")
        keep_alive = tempfile.TemporaryDirectory(prefix="platoon-")
        out_path = Path(keep_alive.name) / "campaign"
    else:
        out_path = Path(out)
    if progress is True:
        cb: Optional[Callable[[int, int, int], Any]] = _StderrProgress()
    elif progress is False or progress is None:
        cb = None
    elif callable(progress):
        cb = progress
    else:
        raise TypeError("progress: expected True, False or a callable(done, total, resumed)")
    final = _platoon.run_campaign(
        source,
        text,
        os.fspath(out_path),
        runs,
        seed,
        backend,
        threads,
        chunk or 0,
        bool(resume),
        cb,
        format,
    )
    res = CampaignResult(Path(final), keep_alive)
    for w in res.warnings:
        _warnings.warn(w, TwinWarning, stacklevel=2)
    return res


def scenario(
    name: str,
    *,
    duration: Optional[float] = None,
    dt: Optional[float] = None,
    precision: str = "f64",
    lane_keeping: bool = False,
) -> Tuple[Any, Dict[str, Any]]:
    """Runs one of the seed paper's scenarios, as ``platoon scenario NAME``.

    Parameters
    ----------
    name
        ``"normal"``, ``"faulty"``, ``"reconfigured"`` or ``"stop"``.
    duration
        Horizon [s] (``--duration``; default 60, 90 for stop).
    dt
        Integration step [s] (``--dt``; default 0.001).
    precision
        ``"f64"`` (the reference) or ``"f32"`` (what the GPU kernel uses).
    lane_keeping
        Closed-loop lane keeping (``--lane-keeping``).

    Returns
    -------
    (pandas.DataFrame, dict)
        The time series (the columns of timeseries.csv, float64) and the
        summary (summary.json's content). Nothing is written.

    An unknown option is a TypeError naming it; a bad value an InputError.
    """
    for k, v in (("duration", duration), ("dt", dt)):
        if v is not None and (isinstance(v, bool) or not isinstance(v, (int, float))):
            raise InputError(f"{k}={v!r}: expected a number of seconds")
    csv, summary = _platoon.scenario(
        name,
        None if duration is None else float(duration),
        None if dt is None else float(dt),
        precision,
        bool(lane_keeping),
    )
    return _bytes_frame(csv), json.loads(summary)


def _strings(name: str, v: Union[str, Iterable[str]]) -> list:
    if isinstance(v, str):
        return [v]
    out = list(v)
    for s in out:
        if not isinstance(s, str):
            raise InputError(f"{name}: expected sensor names (str), got {s!r}")
    return out


def fsm(
    model: Optional[str] = None,
    all_relations: bool = False,
    add_sensor: Union[str, Iterable[str]] = (),
    remove_sensor: Union[str, Iterable[str]] = (),
):
    """The fault signature matrix of a bond-graph model, as ``platoon fsm``.

    Parameters
    ----------
    model
        A shipped model name (``"robucar_wheel"``, ``"robucar_body"``) or a
        model file; default: the RobuCar wheel.
    all_relations
        Every minimal redundant relation, not only the paper's two.
    add_sensor, remove_sensor
        What-if sensor changes (``--add-sensor``, ``--remove-sensor``).

    Returns
    -------
    pandas.DataFrame
        Rows: the relations (residuals); columns: the components; values
        0/1 (uint8). ``df.attrs`` holds the rest of ``platoon fsm --json``:
        ``model``, ``monitorable``, ``isolable`` (dicts by component) and
        ``arrs``.
    """
    import pandas as pd

    text = _platoon.fsm(
        model,
        bool(all_relations),
        _strings("add_sensor", add_sensor),
        _strings("remove_sensor", remove_sensor),
    )
    j = json.loads(text)
    # the JSON's matrix has a row per component; the frame a row per relation
    df = pd.DataFrame(
        [list(r) for r in zip(*j["matrix"])] if j["matrix"] else [],
        index=pd.Index(j["residuals"], name="relation"),
        columns=j["components"],
    ).astype("uint8")
    df.columns.name = "component"
    df.attrs["model"] = j["model"]
    df.attrs["monitorable"] = dict(zip(j["components"], j["monitorable"]))
    df.attrs["isolable"] = dict(zip(j["components"], j["isolable"]))
    df.attrs["arrs"] = j["arrs"]
    return df


def replay(
    out_dir: Union[str, "os.PathLike[str]"],
    run: int,
    policy: Optional[str] = None,
    point: Optional[int] = None,
) -> Tuple[Any, Dict[str, Any]]:
    """Re-creates one run of a finished campaign output in full, as
    ``platoon campaign replay DIR --run N [--policy P] [--point K]``
    (nothing written; ``point``: the sweep point, required for a sweep's
    output, refused for a plain campaign's).

    Returns ``(timeseries DataFrame, summary dict)``; the summary has a
    ``"replay"`` entry: campaign, seed, run, policy, the stored
    ``runs_csv_row``, ``matches_stored_row`` and ``mismatches`` (column,
    stored, replayed). A replayed row that differs from the stored one is a
    PlatoonError, as in the CLI, unless the rows came from the GPU (then a
    ``RuntimeWarning``: the GPU agrees with the CPU within parity, not bit
    for bit).
    """
    import warnings

    run = _check_int("run", run, 0)
    point = _check_int("point", point, 0)
    csv, summary, info = _platoon.replay(os.fspath(out_dir), run, policy, point)
    summary = json.loads(summary)
    info = json.loads(info)
    summary["scenario"] = "replay"
    summary["replay"] = info
    if info["mismatches"]:
        what = "; ".join(
            f"{m['column']}: stored '{m['stored']}', replayed '{m['replayed']}'"
            for m in info["mismatches"]
        )
        if info["stored_rows_from_gpu"]:
            warnings.warn(
                f"the campaign ran on the GPU ({info['adapter']}), whose rows agree with "
                f"the CPU kernel's within parity, not bit for bit; this replay differs in: {what}",
                RuntimeWarning,
                stacklevel=2,
            )
        else:
            raise PlatoonError(f"the replayed row differs from the stored row of runs.csv ({what})")
    return _bytes_frame(csv), summary


def calibrate(
    path: Union[str, "os.PathLike[str]"],
    false_alarm_rate: float = 0.01,
    confidence: float = 0.95,
    runs: Optional[int] = None,
    seed: Optional[int] = None,
    threads: Optional[int] = None,
) -> Dict[str, Any]:
    """Thresholds for a false-alarm rate, as ``platoon campaign calibrate
    FILE --json`` (the same JSON object, as a dict).

    ``false_alarm_rate`` in (0, 1); ``confidence`` in (0.5, 1); ``runs`` and
    ``seed`` override the file's. Runs on the CPU backend, writes nothing.
    """
    for k, v, lo in (("false_alarm_rate", false_alarm_rate, 0.0), ("confidence", confidence, 0.5)):
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not (lo < v < 1.0):
            raise InputError(f"{k}={v!r}: expected a number strictly between {lo:g} and 1")
    runs = _check_int("runs", runs, 1)
    seed = _check_int("seed", seed, 0)
    threads = _check_int("threads", threads, 1)
    text = _platoon.calibrate(
        os.fspath(path), float(false_alarm_rate), float(confidence), runs, seed, threads
    )
    return json.loads(text)
