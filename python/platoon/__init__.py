"""Monte Carlo fault campaigns over bond-graph models of vehicle platoons.

``platoon`` is the Python face of the ``platoon`` Rust engine: the same
campaign files, the same engine and the same output files as the
``platoon`` command line, with the results as pandas DataFrames.

>>> import platoon
>>> res = platoon.run_campaign("campaigns/quick.toml", runs=8, backend="cpu")
>>> res.summary_json["policies"]["paper"]["success"]["rate"]  # doctest: +SKIP

Functions: :func:`run_campaign`, :func:`validate`, :func:`merge`,
:func:`scenario`, :func:`fsm`, :func:`calibrate`, :func:`replay`,
:func:`devices`. Exceptions: :class:`InputError` (what the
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
from typing import (
    TYPE_CHECKING,
    Any,
    Callable,
    Dict,
    Iterable,
    List,
    Literal,
    Mapping,
    Optional,
    Tuple,
    Union,
)

if TYPE_CHECKING:  # pragma: no cover
    import pandas

from . import _platoon
from ._platoon import InputError, PlatoonError

# the exceptions show as platoon.InputError, platoon.PlatoonError
for _e in (InputError, PlatoonError):
    try:
        _e.__module__ = "platoon"
    except (AttributeError, TypeError):  # pragma: no cover
        pass

__all__ = [
    "CampaignResult",
    "InputError",
    "PlatoonError",
    "TwinWarning",
    "calibrate",
    "devices",
    "fsm",
    "merge",
    "replay",
    "run_campaign",
    "scenario",
    "search",
    "SearchResult",
    "validate",
    "__version__",
]

__version__: str = _platoon.__version__

#: The outcome classes of a run (``outcome``, ``twin_outcome``), in order:
#: the categories of those columns whatever the rows hold.
OUTCOMES: Tuple[str, ...] = ("nominal", "degraded", "failed", "diverged")

#: The fault components (Table 1; ``faults.component``, ``roc.component``
#: without ``all``), in the engine's order.
COMPONENTS: Tuple[str, ...] = ("U_m", "R_m", "D_f:i", "L_m", "k", "D_f:w", "R_a", "J_a", "tau")

#: The fault profiles (``faults.profile``).
PROFILES: Tuple[str, ...] = ("abrupt", "incipient", "intermittent")

#: Column dtypes of ``runs.csv`` (docs/interface.md), the same whether the
#: frame is read from the CSV or from ``runs.parquet``: counts are signed
#: ``int64`` (so differences of counts do not wrap), ``policy`` a category
#: in the campaign file's order, ``outcome``/``twin_outcome`` categories of
#: :data:`OUTCOMES`, ``fault_delays_s`` a list of floats per row (one per
#: injected fault, NaN: not detected), ``spacing_errors_m`` one per vehicle. Float columns read an empty cell as
#: NaN, string columns as "".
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
    "fault_delays_s": "list[float64]",
    "twin_outcome": "category",
    "twin_failure": "str",
    "collision_margin_m": "float64",
    "lane_margin_m": "float64",
    "progress_margin": "float64",
    "vehicles": "int64",
    "max_spacing_error_m": "float64",
    "spacing_amplification": "float64",
    "min_ttc_s": "float64",
    "speed_undershoot_m_s": "float64",
    "speed_overshoot_m_s": "float64",
    "spacing_errors_m": "list[float64]",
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

#: Units of the ``runs`` columns (``df.attrs["units"]``; the Parquet
#: files' ``platoon.units`` metadata says the same).
RUNS_UNITS: Dict[str, str] = {
    "run": "index",
    "policy": "name",
    "outcome": "class",
    "collision": "1/0",
    "lane_departure": "1/0",
    "progress_ratio": "-",
    "vehicles_removed": "count",
    "faults_injected": "count",
    "faults_detected": "count",
    "first_detection_delay_s": "s",
    "false_alarm": "1/0",
    "wheels_freed": "count",
    "cases": "labels",
    "min_gap_m": "m",
    "max_abs_y_m": "m",
    "fault_delays_s": "s",
    "twin_outcome": "class",
    "twin_failure": "labels",
    "collision_margin_m": "m",
    "lane_margin_m": "m",
    "progress_margin": "-",
    "vehicles": "count",
    "max_spacing_error_m": "m",
    "spacing_amplification": "-",
    "min_ttc_s": "s",
    "speed_undershoot_m_s": "m/s",
    "speed_overshoot_m_s": "m/s",
    "spacing_errors_m": "m",
}

#: Units of the ``faults`` columns.
FAULTS_UNITS: Dict[str, str] = {
    "run": "index",
    "vehicle": "number",
    "wheel": "number",
    "component": "name",
    "profile": "name",
    "magnitude": "see docs/interface.md",
    "onset_s": "s",
    "sensor_mode": "name",
    "ramp_s": "s",
    "period_s": "s",
    "duty": "-",
}

#: Column dtypes of ``summary.csv``.
SUMMARY_DTYPES: Dict[str, str] = {
    "policy": "category",
    "metric": "str",
    "estimate": "float64",
    "ci_low": "float64",
    "ci_high": "float64",
    "n": "Int64",
}


#: The column that gives each list column's length (the Parquet schema's).
LIST_LENGTHS: Dict[str, str] = {
    "fault_delays_s": "faults_injected",
    "spacing_errors_m": "vehicles",
}


def _delays(cell: str, n: int) -> list:
    """A list column's CSV text (``;``-joined, an empty entry NaN: for
    ``fault_delays_s`` a fault not detected) as the list of floats the
    Parquet file holds; ``n`` its length column's value."""
    if n == 0:
        return []
    return [float(x) if x != "" else float("nan") for x in cell.split(";")]


def _categories(dtypes: Mapping[str, str], policies: Optional[list]) -> Dict[str, list]:
    """The fixed categories of each category column of a table."""
    fixed = {
        "outcome": list(OUTCOMES),
        "twin_outcome": list(OUTCOMES),
        "component": list(COMPONENTS),
        "profile": list(PROFILES),
    }
    if policies is not None:
        fixed["policy"] = list(policies)
    return {c: fixed[c] for c, t in dtypes.items() if t == "category" and c in fixed}


def _typed(df, dtypes: Mapping[str, str], policies: Optional[list], units: Optional[Mapping[str, str]]):
    """``df`` (read from a CSV or a Parquet file) with the table's one
    schema: ``dtypes``, the fixed categories, units in ``attrs``."""
    import pandas as pd

    cats = _categories(dtypes, policies)
    for c, t in dtypes.items():
        if c not in df.columns:
            continue
        if t in ("category", "str"):
            # an empty CSV cell is the empty text; Parquet stores it as null
            df[c] = df[c].fillna("")
        if t == "category":
            values = df[c].astype("str")
            if c in cats:
                # values outside the fixed list (a newer engine) are kept
                extra = [v for v in dict.fromkeys(values) if v not in cats[c]]
                df[c] = pd.Categorical(values, categories=cats[c] + extra, ordered=False)
            else:
                df[c] = values.astype("category")
        elif t == "list[float64]":
            df[c] = [
                [float("nan") if x is None else float(x) for x in v]
                for v in df[c]
            ]
        elif t == "bool":
            df[c] = df[c].astype("bool")
        elif t == "str":
            df[c] = df[c].astype("str")
        else:
            df[c] = df[c].astype(t)
    if "point" in df.columns:
        df["point"] = df["point"].astype("int64")
    if units is not None:
        df.attrs["units"] = {c: units[c] for c in df.columns if c in units}
    return df


def _read_csv(
    source: Any,
    dtypes: Mapping[str, str],
    policies: Optional[list] = None,
    units: Optional[Mapping[str, str]] = None,
):
    """A CSV the engine wrote, in the table's schema (empty float cells: NaN)."""
    import pandas as pd

    floats = [c for c, t in dtypes.items() if t.startswith("float") or t == "Int64"]
    bools = [c for c, t in dtypes.items() if t == "bool"]
    read_as = {
        c: ("str" if t in ("str", "category", "list[float64]") else t) for c, t in dtypes.items()
    }
    for c in bools:
        read_as[c] = "int8"
    df = pd.read_csv(
        source,
        dtype=read_as,
        keep_default_na=False,
        na_values={c: [""] for c in floats},
    )
    for c, t in dtypes.items():
        if t == "list[float64]" and c in df.columns:
            df[c] = [_delays(cell, n) for cell, n in zip(df[c], df[LIST_LENGTHS[c]])]
    return _typed(df, dtypes, policies, units)


def _read_parquet(path: Path, dtypes: Mapping[str, str], policies: Optional[list], units):
    """A Parquet file the engine wrote, in the same schema as its CSV."""
    import pandas as pd

    return _typed(pd.read_parquet(path), dtypes, policies, units)


def _bytes_frame(csv: bytes):
    """A time series (timeseries.csv bytes): float64 columns, the flags
    (``vehN.in_platoon``, ``vehN.in_lane``) bool."""
    import pandas as pd

    df = pd.read_csv(io.BytesIO(csv), dtype="float64")
    for c in df.columns:
        if c.endswith(".in_platoon") or c.endswith(".in_lane"):
            df[c] = df[c].astype("bool")
    return df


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

    def policies(self) -> List[str]:
        """The campaign's policies in its file's order (the categories of
        every ``policy`` column)."""
        if "policies" not in self._cache:
            order = _read_csv(self.out / "summary.csv", {"policy": "str"})["policy"]
            self._cache["policies"] = list(dict.fromkeys(order))
        return self._cache["policies"]

    def _frame(self, name: str, dtypes: Mapping[str, str], units=None):
        if name not in self._cache:
            path = self.out / name
            parquet = path.with_suffix(".parquet")
            if not path.exists() and parquet.exists():
                # an output written with format="parquet": the same schema
                self._cache[name] = _read_parquet(parquet, dtypes, self.policies(), units)
            else:
                self._cache[name] = _read_csv(path, dtypes, self.policies(), units)
        return self._cache[name]

    @property
    def runs(self) -> pandas.DataFrame:
        """``runs.csv`` as a pandas DataFrame."""
        return self._frame("runs.csv", RUNS_DTYPES, RUNS_UNITS)

    @property
    def faults(self) -> pandas.DataFrame:
        """``faults.csv`` as a pandas DataFrame."""
        return self._frame("faults.csv", FAULTS_DTYPES, FAULTS_UNITS)

    @property
    def summary(self) -> pandas.DataFrame:
        """``summary.csv`` as a pandas DataFrame (``policy`` a category in
        the file's order)."""
        if "summary.csv" not in self._cache:
            self._cache["summary.csv"] = _read_csv(
                self.out / "summary.csv", SUMMARY_DTYPES, self.policies()
            )
        return self._cache["summary.csv"]

    @property
    def points(self) -> Optional[pandas.DataFrame]:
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
    def roc(self) -> Optional[pandas.DataFrame]:
        """``roc.csv`` (the threshold ROC of a campaign with ``[fdi] roc``:
        per policy, level and component) as a pandas DataFrame; None
        without a ROC."""
        path = self.out / "roc.csv"
        if not path.exists():
            return None
        if "roc.csv" not in self._cache:
            import pandas as pd

            df = pd.read_csv(path)
            df["policy"] = pd.Categorical(df["policy"].astype(str), categories=self.policies())
            comps = ["all", *COMPONENTS]
            comps += [c for c in dict.fromkeys(df["component"].astype(str)) if c not in comps]
            df["component"] = pd.Categorical(df["component"].astype(str), categories=comps)
            self._cache["roc.csv"] = df
        return self._cache["roc.csv"]

    @property
    def detectability(self) -> Optional[pandas.DataFrame]:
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
    def rare(self) -> Optional[pandas.DataFrame]:
        """A ``[rare]`` campaign's estimates (``summary.json``'s ``rare``),
        one row per policy in the file's order: ``policy, estimate,
        std_error, ci_low, ci_high, relative_error, simulations, hits, ess,
        runs, trusted, warning`` (``warning``: why not to trust it, or
        ``None``); ``None`` for a plain campaign. The stages, the proposal
        and the convergence are in ``summary_json["rare"]``."""
        r = self.summary_json.get("rare")
        if r is None:
            return None
        if "rare" not in self._cache:
            import pandas as pd

            cols = ["estimate", "std_error", "ci_low", "ci_high", "relative_error",
                    "simulations", "hits", "ess", "runs", "trusted", "warning"]
            rows = [{"policy": p, **{k: r["policies"][p][k] for k in cols}} for p in r["order"]]
            df = pd.DataFrame(rows, columns=["policy", *cols])
            df["policy"] = pd.Categorical(df["policy"], categories=r["order"])
            for c in ("estimate", "std_error", "ci_low", "ci_high", "relative_error", "ess"):
                df[c] = df[c].astype("float64")
            self._cache["rare"] = df
        return self._cache["rare"]

    @property
    def rare_runs(self) -> Optional[pandas.DataFrame]:
        """A ``[rare]`` campaign's ``rare_runs.csv`` (the final stage's runs:
        ``run, policy, event, weight, outcome``, the three margins and the
        run's ``faults``); ``None`` for a plain campaign."""
        path = self.out / "rare_runs.csv"
        if not path.exists():
            return None
        if "rare_runs" not in self._cache:
            import pandas as pd

            df = pd.read_csv(path, keep_default_na=False, na_values=[""],
                             dtype={"run": "int64", "policy": "str", "event": "int64",
                                    "outcome": "str", "faults": "str"})
            df["event"] = df["event"].astype(bool)
            df["faults"] = df["faults"].fillna("")
            order = self.summary_json["rare"]["order"]
            df["policy"] = pd.Categorical(df["policy"], categories=order)
            df["outcome"] = pd.Categorical(df["outcome"], categories=list(OUTCOMES))
            self._cache["rare_runs"] = df
        return self._cache["rare_runs"]

    @property
    def warnings(self) -> List[str]:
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
        order = list(self.policies())
        order += [p for p in blocks if p not in order]
        return [(p, blocks[p]) for p in order if p in blocks]

    @property
    def attributable(self) -> pandas.DataFrame:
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
    def attributable_paired(self) -> pandas.DataFrame:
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
        """The tables as polars DataFrames, in the same schema as the pandas
        frames (categories as ``pl.Categorical``, ``fault_delays_s`` a
        ``List(Float64)``): ``{"runs", "faults", "summary"}``, and
        ``"points"``, ``"roc"`` where the output has them.

        Raises ImportError (saying how to install it) when polars is missing.
        """
        try:
            import polars as pl
        except ImportError as e:
            raise ImportError(
                "CampaignResult.to_polars() needs polars: pip install polars "
                "(or pip install 'platoon[polars]')"
            ) from e
        frames = {"runs": self.runs, "faults": self.faults, "summary": self.summary}
        if self.points is not None:
            frames["points"] = self.points
        if self.roc is not None:
            frames["roc"] = self.roc
        return {k: pl.from_pandas(v) for k, v in frames.items()}

    def _rare_html(self, rare: Dict[str, Any]) -> str:
        """A ``[rare]`` result's notebook view: per policy the estimate with
        its 95 % interval, its relative error, hits, effective sample size
        and whether to trust it."""
        import html

        rows = []
        for p in rare["order"]:
            e = rare["policies"][p]
            trust = "yes" if e["trusted"] else "no: " + str(e["warning"])
            rows.append(
                "<tr><td>{}</td><td>{:.3e} [{:.3e}, {:.3e}]</td><td>{}</td><td>{}</td><td>{:.1f}</td><td>{}</td></tr>".format(
                    html.escape(p), e["estimate"], e["ci_low"], e["ci_high"],
                    "nan" if e["relative_error"] is None else f"{e['relative_error']:.3f}",
                    e["hits"], e["ess"], html.escape(trust),
                )
            )
        warn = rare.get("adaptation_warning")
        return (
            "<div><b>{}</b>: P({}) by importance sampling, {} simulations{}"
            "<table><tr><th>policy</th><th>estimate [95 % CI]</th><th>relative error</th>"
            "<th>hits</th><th>ESS</th><th>trusted</th></tr>{}</table></div>"
        ).format(
            html.escape(str(self.summary_json.get("campaign", ""))),
            html.escape(rare["event"]),
            rare["simulations"],
            "" if warn is None else "<br><i>" + html.escape(warn) + "</i>",
            "".join(rows),
        )

    def _repr_html_(self) -> str:
        """A notebook's view: per policy, success and the attributable
        failure rate with their 95 % intervals, and each paired difference."""
        import html

        rare = self.summary_json.get("rare")
        if rare is not None:
            return self._rare_html(rare)
        rows = []
        for p, s in self._policies_in_file_order():
            su, af = s["success"], s["attributable_failure"]
            rows.append(
                "<tr><td>{}</td><td>{:.3f} [{:.3f}, {:.3f}]</td><td>{}/{} = {:.3f} [{:.3f}, {:.3f}]</td><td>{}</td></tr>".format(
                    html.escape(p),
                    su["rate"],
                    su["ci_low"],
                    su["ci_high"],
                    af["k"],
                    af["n"],
                    af["rate"],
                    af["ci_low"],
                    af["ci_high"],
                    html.escape(
                        ", ".join(
                            f"{o} {d['difference']:+.3f} [{d['ci_low']:+.3f}, {d['ci_high']:+.3f}]"
                            for o, d in s["attributable_vs"].items()
                        )
                    ),
                )
            )
        sj = self.summary_json
        title = html.escape(str(sj.get("campaign", "")))
        point = " (point 0 of the sweep)" if "points" in sj else ""
        return (
            f"<div><b>platoon campaign {title}</b>{point}: {sj.get('runs', '')} runs, "
            f"<code>{html.escape(str(self.out))}</code>"
            "<table><thead><tr><th>policy</th><th>success [95 % CI]</th>"
            "<th>attributable failure [95 % CI]</th><th>difference to each other policy [95 % CI]</th>"
            "</tr></thead><tbody>" + "".join(rows) + "</tbody></table></div>"
        )

    def __repr__(self) -> str:
        return f"CampaignResult(out={str(self.out)!r})"


class _TqdmProgress:
    """A notebook-aware bar (tqdm.auto: a widget in Jupyter, a text bar
    elsewhere), runs as its unit; the resumed runs count in the position."""

    def __init__(self) -> None:
        from tqdm.auto import tqdm

        self.bar = tqdm(total=None, unit="run", desc="platoon", leave=True)

    def __call__(self, done: int, total: int, resumed: int) -> None:
        if self.bar.total != total:
            self.bar.total = total
        self.bar.update(done - self.bar.n)

    def close(self) -> None:
        self.bar.close()


def _progress_display():
    """tqdm's bar where tqdm is installed, else a line on stderr."""
    try:
        import tqdm.auto  # noqa: F401
    except ImportError:
        return _StderrProgress()
    return _TqdmProgress()


class _StderrProgress:
    """A one-line progress display on stderr (redrawn in place on a terminal)."""

    def __init__(self) -> None:
        self.start = time.monotonic()
        self.last = 0.0
        self.tty = sys.stderr.isatty()

    def __call__(self, done: int, total: int, resumed: int) -> None:
        now = time.monotonic()
        if done <= resumed and done < total:
            # nothing computed yet: no rate to show
            return
        if done < total and now - self.last < (0.2 if self.tty else 5.0):
            return
        self.last = now
        el = max(now - self.start, 1e-9)
        rate = (done - resumed) / el
        eta = f"ETA {(total - done) / rate:.0f} s" if rate > 0 else "ETA ?"
        width = 30
        fill = int(width * done / total) if total else width
        line = (
            f"[{'#' * fill}{'.' * (width - fill)}] {done}/{total} runs "
            f"{rate:.1f} runs/s {eta}"
        )
        if self.tty:
            sys.stderr.write("\r" + line + ("\n" if done >= total else ""))
        else:
            sys.stderr.write(line + "\n")
        sys.stderr.flush()


def _check_int(name: str, v: Optional[int], lo: int) -> Optional[int]:
    """``v`` as an int (a numpy integer too), or an InputError naming the
    argument."""
    import numbers

    if v is None:
        return None
    if isinstance(v, bool) or not isinstance(v, numbers.Integral):
        raise InputError(f"{name}={v!r}: expected a whole number")
    v = int(v)
    if v < lo:
        raise InputError(f"{name}={v}: expected a whole number >= {lo}")
    return v


def _check_shard(shard: Any) -> Optional[Tuple[int, int]]:
    """``shard=(K, N)`` as two whole numbers (numpy integers included), or
    None; the range 1 <= K <= N is the engine's check."""
    if shard is None:
        return None
    if not (isinstance(shard, (tuple, list)) and len(shard) == 2):
        raise InputError(f"shard={shard!r}: expected (K, N) with 1 <= K <= N, e.g. (2, 8)")
    return (_check_int("shard[0]", shard[0], 1), _check_int("shard[1]", shard[1], 1))


def _plain(value: Any, path: str) -> Any:
    """A campaign dict's value as plain JSON data: numpy scalars and arrays
    as Python numbers and lists, tuples as lists; ``None`` (no TOML value)
    or another type is an InputError naming the key path."""
    import numbers

    if isinstance(value, Mapping):
        return {str(k): _plain(v, f"{path}.{k}" if path else str(k)) for k, v in value.items()}
    if hasattr(value, "tolist") and not isinstance(value, (str, bytes)):
        # a numpy array or scalar
        return _plain(value.tolist(), path)
    if isinstance(value, (list, tuple)):
        return [_plain(v, f"{path}[{i}]") for i, v in enumerate(value)]
    if value is None:
        raise InputError(
            f"{path} = None: a campaign value cannot be None (leave the key out for its default)"
        )
    if isinstance(value, bool) or isinstance(value, str):
        return value
    if isinstance(value, numbers.Integral):
        return int(value)
    if isinstance(value, numbers.Real):
        return float(value)
    raise InputError(
        f"{path} = {value!r}: expected a number, a string, a bool, a list or a table, "
        f"got {type(value).__name__}"
    )


def _key_at(toml_text: str, line: int) -> Optional[str]:
    """The dotted key path of ``line`` (1-based) of the TOML text that
    ``toml_of_json`` wrote from a dict: its table header and its key."""
    table = ""
    lines = toml_text.splitlines()
    for k, text in enumerate(lines[: max(line, 0)], start=1):
        t = text.strip()
        if t.startswith("[") and t.endswith("]"):
            table = t.strip("[]").strip()
            if k == line:
                return table
        elif k == line and "=" in t:
            key = t.split("=", 1)[0].strip().strip('"')
            return f"{table}.{key}" if table else key
    return table or None


def _dict_error(e: Exception, toml_text: str) -> Exception:
    """An InputError of a dict campaign (``<dict>:LINE:COL: message``,
    a line of a TOML text the user never saw) restated at the key path."""
    msg = str(e)
    prefix = "<dict>:"
    if not msg.startswith(prefix):
        return e
    parts = msg[len(prefix) :].split(":", 2)
    if len(parts) < 3 or not parts[0].isdigit():
        return e
    key = _key_at(toml_text, int(parts[0]))
    if key is None:
        return e
    return InputError(f"{key}: {parts[2].strip()}")


#: The CPU kernels (``cpu_kernel=``, the CLI's ``--cpu-kernel``).
CpuKernelName = Literal["auto", "avx512", "avx2", "baseline", "scalar"]


def _check_backend(backend: Any, cpu_kernel: Any) -> None:
    if backend not in ("auto", "cpu", "gpu"):
        raise InputError(f"backend={backend!r}: expected 'auto', 'cpu' or 'gpu'")
    kernels = ("auto", "avx512", "avx2", "baseline", "scalar")
    if cpu_kernel not in kernels:
        raise InputError(
            f"cpu_kernel={cpu_kernel!r}: expected one of " + ", ".join(repr(k) for k in kernels)
        )


def _campaign_source(
    what: str, path_or_dict: Any
) -> Tuple[str, Optional[bytes], Optional[str]]:
    """``(source name, text or None, TOML text of a dict or None)`` of a
    campaign given as a path or a dict."""
    if isinstance(path_or_dict, Mapping):
        toml_text = _platoon.toml_of_json(json.dumps(_plain(path_or_dict, "")))
        return "<dict>", toml_text.encode(), toml_text
    if isinstance(path_or_dict, (str, os.PathLike)):
        return os.fspath(path_or_dict), None, None
    raise TypeError(f"{what}: expected a path or a dict, got {type(path_or_dict).__name__}")


def run_campaign(
    path_or_dict: Union[str, os.PathLike[str], Mapping[str, Any]],
    *,
    runs: Optional[int] = None,
    seed: Optional[int] = None,
    backend: Literal["auto", "cpu", "gpu"] = "auto",
    threads: Optional[int] = None,
    out: Union[str, os.PathLike[str], None] = None,
    progress: Union[bool, Callable[[int, int, int], Any]] = True,
    resume: bool = False,
    chunk: Optional[int] = None,
    format: Literal["csv", "parquet", "both"] = "csv",
    shard: Optional[Tuple[int, int]] = None,
    cpu_kernel: CpuKernelName = "auto",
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
        True: a bar (tqdm's, a widget in Jupyter, where tqdm is installed;
        else a line on stderr); False: none; a callable:
        ``progress(done, total, resumed)``, called as runs finish (about
        every 0.2 s while a chunk runs, and after each chunk; ``resumed``:
        runs read back from an interrupted run's chunks).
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
    shard
        ``(K, N)``: run only shard K of N (``--shard K/N``), the runs
        ``K-1`` N-th of the way through; :func:`merge` joins the N folders
        into the unsharded result, byte for byte.
    cpu_kernel
        The CPU backend's kernel (``--cpu-kernel``): ``"auto"`` (the widest
        SIMD level this CPU has), ``"avx512"``, ``"avx2"``, ``"baseline"``
        (SSE2) or ``"scalar"`` (one platoon at a time, the reference); the
        rows are the same bit for bit.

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

    Warns
    -----
    RuntimeWarning
        ``backend="gpu"`` found no hardware adapter and runs on a software
        one (lavapipe), usually far slower than ``backend="cpu"``.
    TwinWarning
        The campaign's fault-free twins fail.

    The GIL is released while the engine runs.
    """
    runs = _check_int("runs", runs, 1)
    seed = _check_int("seed", seed, 0)
    threads = _check_int("threads", threads, 1)
    chunk = _check_int("chunk", chunk, 0)
    shard = _check_shard(shard)
    if chunk is not None and chunk > 1_000_000:
        raise InputError(f"chunk={chunk}: expected 0 to 1000000 runs per chunk")
    _check_backend(backend, cpu_kernel)
    source, text, toml_text = _campaign_source("run_campaign", path_or_dict)
    keep_alive = None
    if out is None:
        if resume:
            raise InputError("resume=True needs out (the folder of the interrupted run)")
        keep_alive = tempfile.TemporaryDirectory(prefix="platoon-")
        out_path = Path(keep_alive.name) / "campaign"
    else:
        out_path = Path(out)
    if progress is True:
        cb: Optional[Callable[[int, int, int], Any]] = _progress_display()
    elif progress is False or progress is None:
        cb = None
    elif callable(progress):
        cb = progress
    else:
        raise TypeError("progress: expected True, False or a callable(done, total, resumed)")
    try:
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
            shard,
            cpu_kernel,
        )
    except InputError as e:
        if toml_text is not None:
            raise _dict_error(e, toml_text) from None
        raise
    except KeyboardInterrupt:
        partial = out_path.parent / f".{out_path.name}.partial"
        if out is None or not partial.exists():
            raise
        raise KeyboardInterrupt(
            f"interrupted: the complete chunks are in {partial}; run again with "
            f"out={os.fspath(out_path)!r}, resume=True to continue"
        ) from None
    finally:
        if isinstance(cb, _TqdmProgress):
            cb.close()
    res = CampaignResult(Path(final), keep_alive)
    for w in res.warnings:
        _warnings.warn(w, TwinWarning, stacklevel=2)
    return res


#: Column dtypes of ``search.csv`` (docs/interface.md): one row per found
#: run and method, most severe first.
SEARCH_DTYPES: Dict[str, str] = {
    "method": "category",
    "rank": "int64",
    "simulation": "int64",
    "run": "int64",
    "policy": "category",
    "score": "float64",
    "event": "bool",
    "outcome": "category",
    "faults": "str",
    "words": "str",
}


class SearchResult:
    """The result of :func:`search`: a finished worst-case search folder.

    Attributes
    ----------
    out : pathlib.Path
        The output folder (the same files as ``platoon campaign search``:
        search.csv, runs.csv, summary.json, search.svg, report.html).
    found : pandas.DataFrame
        ``search.csv``: per method (``cross_entropy``, ``random``) its most
        severe runs, ``rank`` 1 first, with the simulation that found each,
        its score (the event's margin; NaN: a diverged run, counted as the
        event), whether it reached the event, and its fault-draw words
        (what ``campaign replay`` rebuilds it from).
    runs : pandas.DataFrame
        ``runs.csv``: the found runs' rows (``RUNS_DTYPES``), one per run
        and policy of the campaign.
    summary_json : dict
        ``summary.json`` as a dict (its ``search`` block: per method the
        simulations, ``first_failure``, ``failures``, ``best_score``, the
        trace of the best score against simulations and the top runs with
        their replay commands).
    first_failure : dict
        Per method, the simulation at which it first reached the event
        (None: never within the budget).
    """

    def __init__(self, out: Path, keep_alive: Any = None) -> None:
        self.out: Path = Path(out)
        self._keep_alive = keep_alive
        self._cache: Dict[str, Any] = {}

    @property
    def summary_json(self) -> Dict[str, Any]:
        """``summary.json`` as a dict."""
        if "summary_json" not in self._cache:
            self._cache["summary_json"] = json.loads(
                (self.out / "summary.json").read_text(encoding="utf-8")
            )
        return self._cache["summary_json"]

    @property
    def found(self) -> pandas.DataFrame:
        """``search.csv`` as a pandas DataFrame (``SEARCH_DTYPES``)."""
        if "found" not in self._cache:
            self._cache["found"] = _read_csv(self.out / "search.csv", SEARCH_DTYPES)
        return self._cache["found"]

    @property
    def runs(self) -> pandas.DataFrame:
        """``runs.csv`` (the found runs' rows) as a pandas DataFrame."""
        if "runs" not in self._cache:
            self._cache["runs"] = _read_csv(self.out / "runs.csv", RUNS_DTYPES, None, RUNS_UNITS)
        return self._cache["runs"]

    @property
    def first_failure(self) -> Dict[str, Optional[int]]:
        """Per method, the simulation of its first run at the event."""
        methods = self.summary_json["search"]["methods"]
        return {m: v["first_failure"] for m, v in methods.items()}

    def _repr_html_(self) -> str:
        import html

        methods = self.summary_json["search"]["methods"]
        rows = "".join(
            f"<tr><td>{html.escape(m)}</td><td>{v['failures']}</td>"
            f"<td>{'none' if v['first_failure'] is None else v['first_failure']}</td>"
            f"<td>{'-' if v['best_score'] is None else format(v['best_score'], '.4f')}</td></tr>"
            for m, v in methods.items()
        )
        return (
            f"<div><b>worst-case search</b> <code>{html.escape(str(self.out))}</code>"
            "<table><thead><tr><th>method</th><th>failures</th><th>first failure</th>"
            "<th>lowest score</th></tr></thead><tbody>" + rows + "</tbody></table></div>"
        )

    def __repr__(self) -> str:
        return f"SearchResult(out={str(self.out)!r})"


def search(
    path_or_dict: Union[str, os.PathLike[str], Mapping[str, Any]],
    *,
    out: Union[str, os.PathLike[str], None] = None,
    event: Optional[Literal["collision", "lane_departure", "failed"]] = None,
    policy: Optional[str] = None,
    budget: int = 10_000,
    top: int = 10,
    seed: Optional[int] = None,
    backend: Literal["auto", "cpu", "gpu"] = "auto",
    threads: Optional[int] = None,
    progress: Union[bool, Callable[[int, int], Any]] = True,
    cpu_kernel: CpuKernelName = "auto",
) -> SearchResult:
    """The worst-case search of a campaign's fault draws, as ``platoon
    campaign search`` does: the cross-entropy method as an optimiser over
    the draws beside random search on the same budget, each driving the
    event's severity margin down (docs/campaigns.md, worst-case search).

    Parameters
    ----------
    path_or_dict
        A campaign file with ``[faults]`` (no ``[sweep]``), or a dict of
        its tables.
    out
        The output folder, which must not exist. None: a temporary
        directory that lives as long as the result.
    event
        ``"collision"``, ``"lane_departure"`` or ``"failed"`` (default: the
        file's ``[rare] event``, else ``"failed"``).
    policy
        The policy whose margin is minimised (default: ``[rare] policy``,
        else the lowest over the campaign's policies).
    budget
        Runs per method, 1 to 10,000,000.
    top
        Most severe runs kept per method, 1 to 1000.
    seed, backend, threads, cpu_kernel
        As for :func:`run_campaign`.
    progress
        True: a bar; False: none; a callable ``progress(done, total)``.

    Raises
    ------
    InputError
        A bad campaign or argument (named as here, e.g. ``event='x'``).
    KeyboardInterrupt
        Ctrl-C: the search stops after its current stage; nothing is kept.
    """
    seed = _check_int("seed", seed, 0)
    threads = _check_int("threads", threads, 1)
    budget = _check_int("budget", budget, 1)
    top = _check_int("top", top, 1)
    _check_backend(backend, cpu_kernel)
    source, text, toml_text = _campaign_source("search", path_or_dict)
    keep_alive = None
    if out is None:
        keep_alive = tempfile.TemporaryDirectory(prefix="platoon-")
        out_path = Path(keep_alive.name) / "search"
    else:
        out_path = Path(out)
    if progress is True:
        bar = _progress_display()
        cb: Optional[Callable[[int, int], Any]] = lambda done, total: bar(done, total, 0)
    elif progress is False or progress is None:
        bar, cb = None, None
    elif callable(progress):
        bar, cb = None, progress
    else:
        raise TypeError("progress: expected True, False or a callable(done, total)")
    try:
        final = _platoon.search(
            source,
            text,
            os.fspath(out_path),
            seed,
            event,
            policy,
            budget,
            top,
            backend,
            threads,
            cb,
            cpu_kernel,
        )
    except InputError as e:
        if toml_text is not None:
            raise _dict_error(e, toml_text) from None
        raise
    finally:
        if isinstance(bar, _TqdmProgress):
            bar.close()
    return SearchResult(Path(final), keep_alive)


def merge(
    dirs: Iterable[Union[str, os.PathLike[str]]],
    out: Union[str, os.PathLike[str]],
    *,
    format: Optional[Literal["csv", "parquet", "both"]] = None,
) -> CampaignResult:
    """Merges the shard folders of one campaign into ``out``, as
    ``platoon campaign merge --out OUT DIRS...``: every shard's manifest
    verified, the statistics recomputed from the rows in run order, so the
    result is the unsharded run's byte for byte. ``format``: the row files'
    format (default: the shards' own). ``out`` must not exist.
    """
    paths = [os.fspath(d) for d in dirs]
    if not paths:
        raise InputError("dirs: expected at least one shard folder")
    final = _platoon.merge(paths, os.fspath(out), format)
    return CampaignResult(Path(final))


def scenario(
    name: str,
    *,
    duration: Optional[float] = None,
    dt: Optional[float] = None,
    precision: Literal["f64", "f32"] = "f64",
    lane_keeping: bool = False,
) -> Tuple[pandas.DataFrame, Dict[str, Any]]:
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
) -> pandas.DataFrame:
    """The fault signature matrix of a bond-graph model, as ``platoon fsm``.

    Parameters
    ----------
    model
        A shipped model name (``"robucar_wheel"``, ``"robucar_body"``,
        ``"robucar_link"``) or a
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
    out_dir: Union[str, os.PathLike[str]],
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
    stored, replayed), ``stored_file`` (the file whose row is compared:
    ``runs.csv``, or ``rare_runs.csv`` of a ``[rare]`` campaign's final run,
    whose rebuilt record is ``replayed_row``). A replayed row that differs from the stored one is a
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
    info["runs_csv_row"] = _typed_row(info["runs_csv_row"])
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


def _typed_row(row: Mapping[str, str]) -> Dict[str, Any]:
    """A runs.csv row given as text, with each value in the type its
    column has in :attr:`CampaignResult.runs` (counts int, flags bool,
    empty floats NaN, ``fault_delays_s`` a list of floats)."""
    out: Dict[str, Any] = {}
    for c, v in row.items():
        t = RUNS_DTYPES.get(c, "str")
        if t in ("int64", "Int64"):
            out[c] = int(v)
        elif t == "float64":
            out[c] = float(v) if v != "" else float("nan")
        elif t == "bool":
            out[c] = v == "1"
        elif t == "list[float64]":
            out[c] = _delays(v, int(row.get(LIST_LENGTHS.get(c, ""), "1") or 0))
        else:
            out[c] = v
    return out


def calibrate(
    path: Union[str, os.PathLike[str]],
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


def validate(
    path_or_dict: Union[str, os.PathLike[str], Mapping[str, Any]],
    *,
    runs: Optional[int] = None,
    seed: Optional[int] = None,
    shard: Optional[Tuple[int, int]] = None,
    estimate: bool = True,
    backend: Literal["auto", "cpu", "gpu"] = "auto",
    threads: Optional[int] = None,
    cpu_kernel: CpuKernelName = "auto",
    calibrate_s: float = 0.3,
) -> Dict[str, Any]:
    """Checks a campaign as :func:`run_campaign` would and measures how long
    it would take, as ``platoon campaign validate``; nothing is written.

    Returns a dict: ``campaign``, ``source``, ``sha256``, ``seed``, ``runs``
    (this shard's), ``campaign_runs``, ``shard``, ``run_range``,
    ``policies``, ``points``, ``lanes`` (runs x (policies + the fault-free
    twin) x points), ``steps_per_lane``, ``platoon_steps``, ``roc_levels``
    and ``estimate``: with ``estimate=True`` (and runs to do) the measured
    ``seconds`` the run would take on the chosen backend, from running the
    campaign's first lanes for at least ``calibrate_s`` seconds (0.01 to
    60), with ``platoon_steps_per_s``, ``backend``, ``adapter`` and the
    calibration batch (writing the rows and reports is not included);
    else None.

    A bad campaign or argument is an :class:`InputError`, as in
    :func:`run_campaign`.
    """
    runs = _check_int("runs", runs, 1)
    seed = _check_int("seed", seed, 0)
    threads = _check_int("threads", threads, 1)
    shard = _check_shard(shard)
    if isinstance(calibrate_s, bool) or not isinstance(calibrate_s, (int, float)):
        raise InputError(f"calibrate_s={calibrate_s!r}: expected a number of seconds")
    _check_backend(backend, cpu_kernel)
    source, text, toml_text = _campaign_source("validate", path_or_dict)
    try:
        out = _platoon.validate(
            source,
            text,
            runs,
            seed,
            shard,
            backend,
            threads,
            cpu_kernel,
            float(calibrate_s) if estimate else None,
        )
    except InputError as e:
        if toml_text is not None:
            raise _dict_error(e, toml_text) from None
        raise
    return json.loads(out)


def devices() -> List[Dict[str, Any]]:
    """The machine's compute devices, as ``platoon devices --json``: each
    GPU adapter wgpu sees (``kind`` "gpu": ``name``, ``device_type``,
    ``backend``, ``driver``, ``hardware``; a software adapter has
    ``hardware`` False), then the CPU backend (``kind`` "cpu", with its
    ``threads`` and SIMD kernel in ``driver``)."""
    return json.loads(_platoon.devices())
