"""runs.parquet and faults.parquet as pandas, polars and pyarrow read them.

Runs the CLI (PLATOON_BIN, else `platoon` on PATH) on a small campaign with
`--format both` and checks the Parquet files against the CSVs of the same
run: column types (booleans, signed integers, doubles, strings, a list of
doubles for the per-fault delays), row counts and every value, and the
campaign's identity in the file metadata. Run from the repository root
(tests/it/parquet.rs does, with PLATOON_BIN set).
"""

import json
import math
import os
import shutil
import subprocess
from pathlib import Path

import pandas as pd
import polars as pl
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

ROOT = Path(__file__).resolve().parents[2]
CAMPAIGN = ROOT / "tests" / "data" / "columnar.toml"

BOOLS = ["collision", "lane_departure", "false_alarm"]
RUN_UINTS = {"run": 64, "vehicles_removed": 32, "faults_injected": 32,
             "faults_detected": 32, "wheels_freed": 32, "vehicles": 32}
RUN_FLOATS = ["progress_ratio", "first_detection_delay_s", "min_gap_m", "max_abs_y_m",
              "collision_margin_m", "lane_margin_m", "progress_margin",
              "max_spacing_error_m", "spacing_amplification", "min_ttc_s",
              "speed_undershoot_m_s", "speed_overshoot_m_s"]
# each list column and the column that gives its length
RUN_LISTS = {"fault_delays_s": "faults_injected", "spacing_errors_m": "vehicles"}
RUN_STRINGS = ["policy", "outcome", "cases"]
FAULT_UINTS = {"run": 64, "vehicle": 32, "wheel": 32}
FAULT_FLOATS = ["magnitude", "onset_s", "ramp_s", "period_s", "duty"]
FAULT_STRINGS = ["component", "profile", "sensor_mode"]


@pytest.fixture(scope="module")
def out(tmp_path_factory):
    exe = os.environ.get("PLATOON_BIN") or shutil.which("platoon")
    assert exe, "set PLATOON_BIN to the platoon binary"
    d = tmp_path_factory.mktemp("parquet") / "out"
    subprocess.run(
        [exe, "campaign", "run", str(CAMPAIGN), "--backend", "cpu", "-q",
         "--chunk", "5", "--format", "both", "--out", str(d)],
        check=True, capture_output=True)
    return d


def csv_frame(path):
    # every cell as its text: the reference the typed columns are checked against
    return pd.read_csv(path, dtype=str, keep_default_na=False)


def number(text):
    return None if text == "" else float(text)


def same_float(a, b):
    if a is None or (isinstance(a, float) and math.isnan(a)):
        return b is None
    return b is not None and (a == b or (math.isinf(a) and a == b))


def delays(text, n):
    if n == 0:
        return []
    return [number(t) for t in text.split(";")]


def test_pyarrow_types_and_metadata(out):
    sha = subprocess.run(["sha256sum", str(CAMPAIGN)], capture_output=True,
                         text=True).stdout.split()[0]
    for name, uints, floats, strings in [
        ("runs", RUN_UINTS, RUN_FLOATS, RUN_STRINGS),
        ("faults", FAULT_UINTS, FAULT_FLOATS, FAULT_STRINGS),
    ]:
        f = pq.ParquetFile(out / f"{name}.parquet")
        schema = f.schema_arrow
        for c, bits in uints.items():
            # signed: a difference of counts does not wrap in any reader
            assert schema.field(c).type == (pa.int64() if bits == 64 else pa.int32()), c
        for c in floats:
            assert schema.field(c).type == pa.float64(), c
        for c in strings:
            assert schema.field(c).type == pa.string(), c
        if name == "runs":
            for c in BOOLS:
                assert schema.field(c).type == pa.bool_(), c
            assert pa.types.is_list(schema.field("fault_delays_s").type)
            assert schema.field("fault_delays_s").type.value_type == pa.float64()
        # dictionary-encoded strings (outcome, policy, component, ...)
        col = f.metadata.row_group(0).column(schema.get_field_index(strings[0]))
        assert any("DICTIONARY" in e for e in col.encodings), col.encodings
        meta = {k.decode(): v.decode() for k, v in f.metadata.metadata.items()}
        assert meta["platoon.campaign"] == "columnar"
        assert meta["platoon.campaign_sha256"] == sha
        assert meta["platoon.seed"] == "12"
        assert meta["platoon.campaign_runs"] == "12"
        assert meta["platoon.shard"] == "1/1"
        assert meta["platoon.run_range"] == "[0, 12]"
        assert meta["platoon.table"] == name
        assert meta["platoon.version"]
        units = json.loads(meta["platoon.units"])
        assert set(units) == set(schema.names)
        # read as categorical when asked: the dictionary survives
        t = pq.read_table(out / f"{name}.parquet", read_dictionary=[strings[0]])
        assert pa.types.is_dictionary(t.schema.field(strings[0]).type)


def test_pandas_values_equal_the_csv(out):
    for name in ["runs", "faults"]:
        text = csv_frame(out / f"{name}.csv")
        df = pd.read_parquet(out / f"{name}.parquet")
        assert list(df.columns) == list(text.columns)
        assert len(df) == len(text) > 0
        uints = RUN_UINTS if name == "runs" else FAULT_UINTS
        floats = RUN_FLOATS if name == "runs" else FAULT_FLOATS
        strings = RUN_STRINGS if name == "runs" else FAULT_STRINGS
        for c in uints:
            assert pd.api.types.is_signed_integer_dtype(df[c]), (c, df[c].dtype)
            assert [str(v) for v in df[c]] == list(text[c]), c
        for c in floats:
            assert pd.api.types.is_float_dtype(df[c]), c
            for a, b in zip(df[c], text[c]):
                assert same_float(a, number(b)), (c, a, b)
        for c in strings:
            # missing: None or NaN, by the pandas version's string dtype
            assert [(v if isinstance(v, str) else "") for v in df[c]] == list(text[c]), c
        if name == "runs":
            for c in BOOLS:
                assert pd.api.types.is_bool_dtype(df[c]), c
                assert [("1" if v else "0") for v in df[c]] == list(text[c]), c
            for c, length in RUN_LISTS.items():
                for got, t, n in zip(df[c], text[c], text[length]):
                    want = delays(t, int(n))
                    got = list(got)
                    assert len(got) == len(want) == int(n), c
                    for a, b in zip(got, want):
                        assert same_float(a, b), (c, got, want)
    # undetected faults are null list elements
    runs = pd.read_parquet(out / "runs.parquet")
    assert any(any(x is None or (isinstance(x, float) and math.isnan(x)) for x in l)
               for l in runs["fault_delays_s"])


def test_polars_values_equal_the_csv(out):
    for name in ["runs", "faults"]:
        text = csv_frame(out / f"{name}.csv")
        df = pl.read_parquet(out / f"{name}.parquet")
        assert df.columns == list(text.columns)
        assert df.height == len(text)
        uints = RUN_UINTS if name == "runs" else FAULT_UINTS
        floats = RUN_FLOATS if name == "runs" else FAULT_FLOATS
        strings = RUN_STRINGS if name == "runs" else FAULT_STRINGS
        for c, bits in uints.items():
            assert df.schema[c] == (pl.Int64 if bits == 64 else pl.Int32), c
            assert [str(v) for v in df[c].to_list()] == list(text[c]), c
        for c in floats:
            assert df.schema[c] == pl.Float64, c
            for a, b in zip(df[c].to_list(), text[c]):
                assert same_float(a, number(b)), (c, a, b)
        for c in strings:
            assert df.schema[c] == pl.String, c
            assert [("" if v is None else v) for v in df[c].to_list()] == list(text[c]), c
        if name == "runs":
            for c in BOOLS:
                assert df.schema[c] == pl.Boolean, c
            for c, length in RUN_LISTS.items():
                assert df.schema[c] == pl.List(pl.Float64), c
                for got, t, n in zip(df[c].to_list(), text[c], text[length]):
                    want = delays(t, int(n))
                    assert len(got) == len(want), c
                    for a, b in zip(got, want):
                        assert same_float(a, b), (c, got, want)
            # a categorical outcome, for group-bys
            cats = df.with_columns(pl.col("outcome").cast(pl.Categorical))
            assert set(cats["outcome"].unique().to_list()) <= {
                "nominal", "degraded", "failed", "diverged"}
