"""Type stubs of the Rust layer `platoon._platoon` (python/src/lib.rs).

The public API is `platoon` (python/platoon/__init__.py); these functions
take checked, positional arguments and return plain data.
"""

from typing import Callable, List, Optional, Tuple

__version__: str

class InputError(ValueError):
    """Bad input: what the CLI exits with code 2 on (file:line:col in the message)."""

class PlatoonError(RuntimeError):
    """Any other failure of the engine."""

def toml_of_json(json: str) -> str:
    """TOML text of a campaign given as JSON text."""

def run_campaign(
    source: str,
    text: Optional[bytes],
    out: str,
    runs: Optional[int],
    seed: Optional[int],
    backend: str,
    threads: Optional[int],
    chunk: int,
    resume: bool,
    progress: Optional[Callable[[int, int, int], object]],
    format: str,
    shard: Optional[Tuple[int, int]] = None,
    cpu_kernel: str = "auto",
) -> str:
    """Runs a campaign (or shard (K, N) of it) into `out`; returns the committed folder."""

def search(
    source: str,
    text: Optional[bytes],
    out: str,
    seed: Optional[int],
    event: Optional[str],
    policy: Optional[str],
    budget: int,
    top: int,
    backend: str,
    threads: Optional[int],
    progress: Optional[Callable[[int, int], object]],
    cpu_kernel: str = "auto",
) -> str:
    """The worst-case search of a campaign into `out`; returns the committed folder."""

def merge(dirs: List[str], out: str, format: Optional[str]) -> str:
    """Merges the shard folders `dirs` into `out`; returns the committed folder."""

def scenario(
    name: str,
    duration: Optional[float],
    dt: Optional[float],
    precision: str,
    lane_keeping: bool,
) -> Tuple[bytes, str]:
    """(timeseries.csv bytes, summary.json text) of a scenario."""

def fsm(
    model: Optional[str],
    all_relations: bool,
    add_sensor: List[str],
    remove_sensor: List[str],
) -> str:
    """`platoon fsm --json`'s text."""

def replay(
    dir: str, run: int, policy: Optional[str], point: Optional[int]
) -> Tuple[bytes, str, str]:
    """(timeseries.csv bytes, summary.json text, replay JSON text)."""

def calibrate(
    path: str,
    false_alarm_rate: float,
    confidence: float,
    runs: Optional[int],
    seed: Optional[int],
    threads: Optional[int],
) -> str:
    """`campaign calibrate --json`'s text."""

def devices() -> str:
    """`platoon devices --json`'s text."""

def validate(
    source: str,
    text: Optional[bytes],
    runs: Optional[int],
    seed: Optional[int],
    shard: Optional[Tuple[int, int]],
    backend: str,
    threads: Optional[int],
    cpu_kernel: str,
    calibrate_s: Optional[float],
) -> str:
    """`campaign validate`'s facts and estimate as JSON text."""
