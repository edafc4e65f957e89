"""Fit the confidence model of ``normalgrasp.confidence`` on simulated benchmark results, or evaluate one.

    python benchmarks/fit_confidence.py RESULTS_DIR [RESULTS_DIR ...] -o src/normalgrasp/data/confidence.json
                                        [--png docs/figures/reliability.png]
    python benchmarks/fit_confidence.py RESULTS_DIR [...] --evaluate-only MODEL_JSON [--png FILE]

Reads every ``results.json`` (schema normalgrasp.sim/1) under the folders and uses every executed
grasp (attempt) of the ``normalgrasp`` planner that records the calibration fields. Prints a
markdown reliability table (in-sample when fitting; held out when evaluating on other seeds).
"""

import argparse
import json
import os
import sys
from pathlib import Path

import numpy as np

from normalgrasp import confidence
from normalgrasp.errors import NormalGraspError, InputError

SCHEMA = "normalgrasp.sim/1"
FIELDS = ("score", "robustness", "guessed_contacts", "width", "opening", "max_opening")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("results", nargs="+", help="folders holding results.json files (searched recursively)")
    parser.add_argument("-o", "--output", help="model JSON to write (e.g. src/normalgrasp/data/confidence.json)")
    parser.add_argument("--evaluate-only", metavar="MODEL_JSON", help="evaluate this model, do not fit")
    parser.add_argument("--png", help="draw the reliability diagram to this PNG")
    parser.add_argument("--bins", type=int, default=10, help="reliability bins over [0, 1] (default 10)")
    args = parser.parse_args(argv)
    if (args.output is None) == (args.evaluate_only is None):
        parser.error("give exactly one of -o/--output and --evaluate-only")
    try:
        run(args)
    except NormalGraspError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return exc.exit_code
    return 0


def run(args) -> None:
    grasps, y, sources, skipped = load_attempts([Path(p) for p in args.results])
    if args.evaluate_only:
        model = confidence.load_model(args.evaluate_only)
        print(f"Evaluating {args.evaluate_only} (fitted on {model['grasps']} grasps) without refitting.\n")
    else:
        model = confidence.fit(confidence.features(*grasps.T), y, fitted_on=sources)
        write_json(Path(args.output), model)
        print(f"Wrote {args.output}.\n")
    predicted = confidence.predict(*grasps.T, model=model)
    rows = confidence.reliability(predicted, y, args.bins)
    print(f"{len(y)} grasps from {len(sources)} result file(s), {int(y.sum())} successes"
          + (f"; {skipped} attempt(s) without the calibration fields skipped" if skipped else "") + ".")
    print(f"Brier score {np.mean((predicted - y) ** 2):.4f}; coefficients "
          + ", ".join(f"{n} {c:+.3f}" for n, c in zip(model["features"], model["coefficients"]))
          + f", intercept {model['intercept']:+.3f}.\n")
    print("\n".join(confidence.reliability_markdown(rows)))
    if args.png:
        reliability_png(rows, Path(args.png), f"{len(y)} grasps" + (", evaluated" if args.evaluate_only else ", in sample"))


def load_attempts(folders: list) -> tuple:
    """``(rows, successes, sources, skipped)``: the argument rows of :func:`confidence.predict`
    ``(n, 6)`` (score, robustness, guessed, width m, opening m, max opening m), ``(n,)`` bool
    outcomes, one note per results file used, and the number of attempts lacking the fields."""
    rows, successes, sources, skipped = [], [], [], 0
    paths = sorted({p for folder in folders for p in _results_files(folder)})
    for path in paths:
        results = json.loads(path.read_text())
        if results.get("schema") != SCHEMA:
            raise InputError(f"{path} is not a {SCHEMA} results file (schema {results.get('schema')!r})")
        m = results["meta"]
        if m["planner"] != "normalgrasp":
            continue
        attempts = [a for t in results["trials"] for a in t.get("attempts", [])]
        usable = [a for a in attempts if all(a.get(f) is not None for f in FIELDS)]
        skipped += len(attempts) - len(usable)
        rows += [[a[f] for f in FIELDS] for a in usable]
        successes += [a["success"] for a in usable]
        sources.append({"results": str(path), "mode": m["mode"], "seed": m["seed"], "trials": m["trials"],
                        "attempts": m["attempts"], "detector_fingerprint": m.get("detector_fingerprint"),
                        "grasps": len(usable)})
    if not rows:
        raise InputError(f"no normalgrasp attempt with calibration fields in {', '.join(map(str, folders))} "
                         f"({len(paths)} results.json file(s), {skipped} attempt(s) without the fields)")
    return np.array(rows, float), np.array(successes, bool), sources, skipped


def _results_files(folder: Path) -> list:
    if not folder.is_dir():
        raise InputError(f"results folder '{folder}' not found")
    return [p.resolve() for p in folder.rglob("results.json")]


def write_json(path: Path, data: dict) -> None:
    """Write ``data`` to ``path`` atomically: a temporary file beside it, then os.replace."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text(json.dumps(data, indent=1) + "\n")
    os.replace(tmp, path)


def reliability_png(rows: list, path: Path, title: str) -> None:
    """The reliability diagram: observed success rate against mean predicted confidence per bin,
    the diagonal, each bin's count as its label (matplotlib, Agg backend)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    full = [r for r in rows if r["count"]]
    fig, ax = plt.subplots(figsize=(4.5, 4.5))
    ax.plot([0, 1], [0, 1], color="0.6", ls="--", lw=1, label="perfect calibration")
    ax.plot([r["mean_predicted"] for r in full], [r["observed"] for r in full], "o-", color="tab:blue", label="bins")
    for r in full:
        ax.annotate(str(r["count"]), (r["mean_predicted"], r["observed"]), textcoords="offset points",
                    xytext=(4, -10), fontsize=8)
    ax.set_xlim(0, 1)
    ax.set_ylim(0, 1)
    ax.set_xlabel("predicted confidence (bin mean)")
    ax.set_ylabel("observed success rate")
    ax.set_title(f"Reliability, {title} (labels: grasps per bin)", fontsize=9)
    ax.legend(loc="upper left", fontsize=8)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp.png")
    fig.savefig(tmp, dpi=100)
    plt.close(fig)
    os.replace(tmp, path)


if __name__ == "__main__":
    sys.exit(main())
