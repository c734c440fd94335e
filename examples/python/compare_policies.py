"""Success rate per reconfiguration policy, with Wilson 95 % intervals.

Runs a campaign with the `platoon` Python package and plots the mission
success rate of each policy (the runs ended nominal or degraded) with the
engine's Wilson 95 % interval (summary.csv), on identical fault draws.

    pip install . matplotlib
    python examples/python/compare_policies.py            # campaigns/policies.toml
    python examples/python/compare_policies.py --campaign campaigns/quick.toml --runs 24

Writes docs/img/compare_policies.png (or --png PATH) and prints the table.
"""

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

import platoon  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--campaign", default=str(ROOT / "campaigns" / "policies.toml"))
    ap.add_argument("--runs", type=int, default=None, help="override the file's run count")
    ap.add_argument("--backend", default="auto", choices=["auto", "cpu", "gpu"])
    ap.add_argument("--png", default=str(ROOT / "docs" / "img" / "compare_policies.png"))
    a = ap.parse_args()

    res = platoon.run_campaign(a.campaign, runs=a.runs, backend=a.backend)
    s = res.summary
    success = s[s["metric"] == "success"].reset_index(drop=True)
    name = res.summary_json.get("campaign", {})
    title = name.get("name", "") if isinstance(name, dict) else str(name)

    fig, ax = plt.subplots(figsize=(6.4, 3.6), dpi=120)
    x = range(len(success))
    lo = success["estimate"] - success["ci_low"]
    hi = success["ci_high"] - success["estimate"]
    ax.bar(x, success["estimate"], color="#4c78a8", alpha=0.85)
    ax.errorbar(x, success["estimate"], yerr=[lo, hi], fmt="none", ecolor="black", capsize=6)
    ax.set_xticks(list(x), success["policy"])
    ax.set_ylim(0, 1.05)
    ax.set_ylabel("mission success rate")
    n = int(success["n"].iloc[0]) if len(success) else 0
    ax.set_title(f"campaign {title}: {n} runs per policy, Wilson 95 % intervals")
    fig.tight_layout()
    Path(a.png).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(a.png)

    for _, r in success.iterrows():
        print(f"{r['policy']:<18} {r['estimate']:.3f} [{r['ci_low']:.3f}, {r['ci_high']:.3f}] n={r['n']}")
    print(f"wrote {a.png}")


if __name__ == "__main__":
    main()
