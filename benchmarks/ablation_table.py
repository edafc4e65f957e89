"""Markdown tables from the runs of ``benchmarks/run_sim_ablation.sh``.

    python benchmarks/ablation_table.py results/

Reads ``RESULTS_DIR/<gripper>/<run>/results.json`` (a run folder straight under RESULTS_DIR,
the layout before grippers, counts for the gripper its results name). Prints, per gripper, the
ablation table (a row per run), the top-3 attempts figure and the success per colour band of
partial_default and complete; then one per-object table over all grippers and each run's
detector fingerprint. Missing runs and grippers are left out.
"""

import json
import sys
from collections import Counter
from pathlib import Path

from normalgrasp.sim.benchmark import contact_rule

RUNS = [
    ("partial_default", "partial, default detector (every addition)"),
    ("partial_no_margins", "partial, default without clearance margins"),
    ("partial_no_hidden", "partial, default without the occlusion check"),
    ("partial_no_palm_hidden", "partial, default without the palm's occlusion check"),
    ("partial_no_depth_search", "partial, default without the depth search near the table"),
    ("partial_no_robustness", "partial, default without the robustness pass"),
    ("partial_no_spread", "partial, default without spreading of the top k"),
    ("partial_no_guess_discount", "partial, default with guessed contacts scored as seen"),
    ("partial_no_holding", "partial, default without holding in the ranking"),
    ("partial_no_walls", "partial, default without the guessed sides under a seen outline"),
    ("partial_no_join", "partial, default with parts held through hidden space left background"),
    ("partial_no_tip_margin", "partial, default with the depth search aiming the fingertips 3 mm above the table, not 5"),
    ("partial_thesis", "partial, thesis method (`--config thesis`)"),
    ("partial_thesis_cone", "partial, thesis method + approach cone"),
    ("partial_all", "partial, default + approach cone"),
    ("partial_attempts3", "partial, default, top 3 grasps in turn"),
    ("partial_tolerant", "partial, default, tolerant contact rule"),
    ("multiview", "multiview (3 views, TSDF fusion)"),
    ("complete", "complete cloud"),
    ("random", "random planner, partial"),
]
REASONS = ("no grasp", "collision on approach", "empty close", "slip", "unstable", "crash", "timeout")
BANDS = ("green", "light green", "yellow", "orange", "red")
PER_OBJECT = ("partial_default", "complete", "multiview", "partial_attempts3", "random")
GRIPPER_ORDER = ("thesis", "short")  # first, in this order; any others after, by name
BAND_RUNS = ("partial_default", "complete")


def load(root: Path) -> dict:
    """``{gripper: {run: results}}`` of every known run found under ``root``."""
    names = [name for name, _ in RUNS]
    found = {}
    for path in sorted(root.glob("*/*/results.json")):
        if path.parent.name in names:
            found.setdefault(path.parent.parent.name, {})[path.parent.name] = json.loads(path.read_text())
    for path in sorted(root.glob("*/results.json")):  # the layout before grippers
        if path.parent.name in names:
            results = json.loads(path.read_text())
            gripper = results["meta"]["detector"]["gripper"].get("name", "thesis")
            found.setdefault(gripper, {}).setdefault(path.parent.name, results)
    rank = {g: i for i, g in enumerate(GRIPPER_ORDER)}
    return {g: {n: found[g][n] for n in names if n in found[g]}
            for g in sorted(found, key=lambda g: (rank.get(g, len(rank)), g))}


def ratio(a: int, b: int) -> str:
    return f"{a}/{b} ({100 * a / b:.0f}%)" if b else f"{a}/{b}"


def executed(trials: list) -> list:
    """Every executed grasp (attempt) of the trials."""
    return [a for t in trials for a in t.get("attempts", [])]


def ablation_table(runs: dict) -> list:
    """A row per run: success, failure reasons, green-band success, green share, planning time."""
    trials_of = {name: runs[name]["trials"] for name, _ in RUNS if name in runs}
    extra = sorted({t["reason"] for ts in trials_of.values() for t in ts if not t["success"]} - set(REASONS))
    reasons = REASONS + tuple(extra)
    lines = ["| run | success | " + " | ".join(reasons) + " | green-band success/green grasps "
             "| trials executing a green grasp | planning s (mean) |",
             "|---|---|" + "---|" * len(reasons) + "---|---|---|"]
    for name, label in RUNS:
        if name not in trials_of:
            continue
        trials = trials_of[name]
        ok = sum(t["success"] for t in trials)
        why = Counter(t["reason"] for t in trials if not t["success"])
        green = [a for a in executed(trials) if a["band"] == "green"]
        green_trials = sum(t.get("band") == "green" for t in trials)
        plan = [t["planning_seconds"] for t in trials if t.get("planning_seconds") is not None]
        mean = f"{sum(plan) / len(plan):.2f}" if plan else "-"
        lines.append(f"| {label} | **{ratio(ok, len(trials))}** | " + " | ".join(str(why.get(r, 0)) for r in reasons)
                     + f" | {sum(a['success'] for a in green)}/{len(green)} | {ratio(green_trials, len(trials))} | {mean} |")
    return lines


def attempts_figure(runs: dict) -> list:
    """The top-3 attempts line: successes overall and by the attempt that succeeded, against top 1."""
    if "partial_attempts3" not in runs:
        return []
    trials = runs["partial_attempts3"]["trials"]
    by_rank = Counter(t["attempts"][-1]["rank"] for t in trials if t["success"] and t.get("attempts"))
    line = (f"Top-3 attempts: {ratio(sum(t['success'] for t in trials), len(trials))} of the trials succeed "
            f"(at attempt 1: {by_rank.get(1, 0)}, 2: {by_rank.get(2, 0)}, 3: {by_rank.get(3, 0)})")
    if "partial_default" in runs:
        top1 = runs["partial_default"]["trials"]
        line += f"; top 1 alone (partial_default): {ratio(sum(t['success'] for t in top1), len(top1))}"
    return [line + "."]


def band_table(runs: dict) -> list:
    """Success per colour band of every executed grasp, for the runs of :data:`BAND_RUNS`."""
    cols = [n for n in BAND_RUNS if n in runs]
    if not cols:
        return []
    lines = ["| band | " + " | ".join(cols) + " |", "|---|" + "---|" * len(cols)]
    for band in BANDS:
        cells = []
        for n in cols:
            grasps = [a for a in executed(runs[n]["trials"]) if a["band"] == band]
            cells.append(ratio(sum(a["success"] for a in grasps), len(grasps)))
        lines.append(f"| {band} | " + " | ".join(cells) + " |")
    return lines


def per_object_table(found: dict) -> list:
    """Successes per object: a column per (gripper, run) of :data:`PER_OBJECT` found."""
    cols = [(g, n) for g, runs in found.items() for n in PER_OBJECT if n in runs]
    if not cols:
        return []
    lines = ["| object | " + " | ".join(f"{g}: {n}" for g, n in cols) + " |", "|---|" + "---|" * len(cols)]
    objects = sorted({t["object"] for g, n in cols for t in found[g][n]["trials"]})
    for obj in objects:
        cells = []
        for g, n in cols:
            ts = [t for t in found[g][n]["trials"] if t["object"] == obj]
            cells.append(f"{sum(t['success'] for t in ts)}/{len(ts)}" if ts else "-")
        lines.append(f"| {obj} | " + " | ".join(cells) + " |")
    return lines


def main(root) -> int:
    root = Path(root)
    found = load(root)
    if not found:
        print(f"no results of known runs under {root} (expected {root}/<gripper>/<run>/results.json)", file=sys.stderr)
        return 1
    out = []
    for gripper, runs in found.items():
        out += [f"## {gripper} gripper", "", *ablation_table(runs), ""]
        figure = attempts_figure(runs)
        out += figure + [""] * bool(figure)
        bands = band_table(runs)
        if bands:
            out += ["Success per colour band (every executed grasp):", "", *bands, ""]
    out += ["## Per object (successes/trials)", "", *per_object_table(found), ""]
    fingerprints = {r["meta"].get("detector_fingerprint") for runs in found.values() for r in runs.values()}
    if len(fingerprints) > 1:
        out += [f"Warning: the runs come from {len(fingerprints)} detector versions (fingerprints differ).", ""]
    for gripper, runs in found.items():
        for name, r in runs.items():
            m = r["meta"]
            out.append(f"- {gripper}/{name}: detector fingerprint {m.get('detector_fingerprint')}, contact rule "
                       f"{contact_rule(m['physics'])}, {r['summary']['trials']} trials, "
                       f"{m.get('seconds')} s wall")
    print("\n".join(out))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1] if len(sys.argv) > 1 else "results"))
