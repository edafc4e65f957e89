"""Execute every one of the top k grasps of single-view benchmark trials, each from the same settled scene.

    python benchmarks/topk_outcomes.py GRIPPER [--objects-only NAME ...] [--trials N] [--k 10] [--seed 0]
                                       [--config FILE.toml] [--json OUT.jsonl]

For each trial of `normalgrasp sim --mode partial --seed SEED` (the same scene, view and plan as
the benchmark's), the detector's top k grasps are each executed from the scene's settled state
(the benchmark executes only the first, or the first three with `--attempts 3` after failures),
under the strict contact rule. Prints, per trial, which ranks lift the object and, at the end,
the share of trials whose top grasp fails while another of the top k lifts it: the room a
better ranking has. ``--json`` writes one row per executed grasp: the detector's fields
(score, robust score, robustness, width, opening, centre offset, guessed contacts, holding,
friction cone, separation) and the outcome, for offline study of a ranking. Reads the shared
YCB objects (default ../shared/data/ycb); needs the `sim` extra.
"""

import argparse
import json
import os
import sys
from pathlib import Path

import numpy as np


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("gripper")
    parser.add_argument("--objects-only", nargs="*", default=None, help="object names (default: every object)")
    parser.add_argument("--trials", type=int, default=10)
    parser.add_argument("--k", type=int, default=10)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--config", default=None)
    parser.add_argument("--json", default=None, help="write one JSON row per executed grasp to this file")
    parser.add_argument("--objects", default=str(Path(__file__).resolve().parents[1].parent / "shared/data/ycb"))
    args = parser.parse_args(argv)

    from normalgrasp.config import load_config
    from normalgrasp.errors import NormalGraspError
    from normalgrasp.pipeline import detect
    from normalgrasp.sim.benchmark import load_assets
    from normalgrasp.sim.params import SimParams
    from normalgrasp.sim.sensor import SensorParams
    from normalgrasp.sim.trial import detector_config, execute, place_and_sense

    try:
        assets = load_assets(args.objects)
        config = detector_config("partial", load_config(args.config, gripper=args.gripper))
    except NormalGraspError as exc:
        sys.exit(f"topk_outcomes: {exc}")
    config = config.replace(ranking={"top_k": max(args.k, config.ranking.top_k)})
    names = [a.name for a in assets]
    chosen = args.objects_only or names
    unknown = [n for n in chosen if n not in names]
    if unknown:
        sys.exit(f"topk_outcomes: unknown object(s) {', '.join(unknown)} (known: {', '.join(names)})")
    rows, top_fails, other_lifts, trials = [], 0, 0, 0
    for name in chosen:
        i = names.index(name)
        for t in range(args.trials):
            scene, _, _, cloud, _ = place_and_sense(assets[i], np.random.SeedSequence([args.seed, i, t]), "partial",
                                                    config, SimParams(), SensorParams())
            result = detect(cloud.points_camera, cloud.normals_camera, config=config,
                            camera2world=cloud.camera2world,
                            viewpoint_world=cloud.camera2world[:3, 3] if cloud.normals_camera is None else None)
            k = min(args.k, len(result))
            outcomes = []
            for r in range(k):
                o = execute(scene, result.grasps2world[r], float(result.openings[r])).to_dict()
                outcomes.append(o)
                rows.append({"object": name, "trial": t, "rank": r + 1, "success": bool(o["success"]),
                             "reason": o["reason"], **_fields(result, r)})
            marks = "".join("+" if o["success"] else "." for o in outcomes) or "(no grasp)"
            print(f"{name} {t}: {marks}", flush=True)
            trials += 1
            if k and not outcomes[0]["success"]:
                top_fails += 1
                other_lifts += any(o["success"] for o in outcomes[1:])
    print(f"\n{trials} trials; the top grasp failed in {top_fails}; in {other_lifts} of those another of the "
          f"top {args.k} lifted the object")
    if args.json:
        tmp = args.json + ".tmp"
        with open(tmp, "w") as f:
            for row in rows:
                f.write(json.dumps(row) + "\n")
        os.replace(tmp, args.json)
    return 0


def _fields(result, r: int) -> dict:
    def f(a):
        return None if a is None or not np.isfinite(a[r]) else float(a[r])

    return {"score": f(result.scores), "robust_score": f(result.robust_scores), "robustness": f(result.robustness),
            "width": f(result.widths), "opening": f(result.openings), "centre_offset": f(result.centre_offsets),
            "guessed_contacts": bool(result.guessed_contacts[r]), "holding": f(result.holding),
            "friction_cone": f(result.friction_cone), "separation": f(result.separations),
            "approach_z": float(result.grasps2world[r][2, 2])}


if __name__ == "__main__":
    sys.exit(main())
