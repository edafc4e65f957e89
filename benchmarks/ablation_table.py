"""Markdown tables from the runs of ``benchmarks/run_sim_ablation.sh``.

    python benchmarks/ablation_table.py results/
"""

import json
import sys
from collections import Counter
from pathlib import Path

RUNS = [
    ("partial_thesis", "partial, thesis method (no completion, no occlusion check)"),
    ("partial_thesis_cone", "partial, thesis method + approach cone (3)"),
    ("partial_default", "partial, + completion and occlusion check (1; the default)"),
    ("partial_all", "partial, + 1 + 3"),
    ("multiview", "multiview (3 views, TSDF fusion)"),
    ("complete", "complete cloud"),
    ("random", "random planner, partial"),
]
REASONS = ("no grasp", "collision on approach", "empty close", "slip", "unstable", "crash")


def main(root) -> int:
    root = Path(root)
    found = {name: json.loads((root / name / "results.json").read_text()) for name, _ in RUNS
             if (root / name / "results.json").is_file()}
    print("| run | success | " + " | ".join(REASONS) + " | green-band success | planning s (mean) |")
    print("|---|---|" + "---|" * len(REASONS) + "---|---|")
    for name, label in RUNS:
        if name not in found:
            continue
        trials = found[name]["trials"]
        ok = sum(t["success"] for t in trials)
        why = Counter(t["reason"] for t in trials if not t["success"])
        green = [t for t in trials if t.get("band") == "green"]
        g_ok = sum(t["success"] for t in green)
        plan = [t["planning_seconds"] for t in trials if t.get("planning_seconds") is not None]
        print(f"| {label} | **{ok}/{len(trials)} ({100 * ok / len(trials):.0f}%)** | "
              + " | ".join(str(why.get(r, 0)) for r in REASONS)
              + f" | {g_ok}/{len(green)} | {sum(plan) / max(len(plan), 1):.2f} |")
    print()
    cols = [n for n in ("partial_default", "multiview", "complete", "random") if n in found]
    print("| object | " + " | ".join(cols) + " |")
    print("|---|" + "---|" * len(cols))
    objects = sorted({t["object"] for n in cols for t in found[n]["trials"]})
    for obj in objects:
        cells = []
        for n in cols:
            ts = [t for t in found[n]["trials"] if t["object"] == obj]
            cells.append(f"{sum(t['success'] for t in ts)}/{len(ts)}")
        print(f"| {obj} | " + " | ".join(cells) + " |")
    print()
    for n in found:
        print(f"- {n}: detector fingerprint {found[n]['meta'].get('detector_fingerprint')}, "
              f"{found[n]['meta'].get('seconds')} s wall")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1] if len(sys.argv) > 1 else "results"))
