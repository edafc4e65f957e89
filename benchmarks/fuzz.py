"""Long fuzzing campaigns over every loader and ``detect``: malformed PLY, PCD, XYZ, NPY/NPZ, PNG
depth, camera-pose, gripper and config TOML files, made from small valid ones by header edits,
truncation and byte flips; generated gripper and config TOML (the real keys, values of any type,
bytes that are not UTF-8) and camera-pose JSON; ``detect`` on small random clouds.

    python benchmarks/fuzz.py --cases 20000            # deterministic (hypothesis derandomized)
    python benchmarks/fuzz.py --cases 5000 --only pcd --seed 3 --show 5
    python benchmarks/fuzz.py --cases 2000 --only generated-detect

Targets (``--only`` keeps those whose name contains its value): each seed file of
``tests/fuzzing.py`` by name (mutated), ``generated-toml``, ``generated-pose.json``,
``generated-detect``; each target gets an equal share of the cases (a campaign of its own).

Each file is read in a child process (tests/fuzzing.py), so a segmentation fault or a hang is
counted, not fatal. Prints the cases run, how each ended (ok, the library's own error, another
exception, a process death, a hang), the distinct signatures of the failures (exception type and
innermost frame; for a death, the seed file and exit code) with a count and an example, and
exits 1 when any case failed.
"""

from __future__ import annotations

import argparse
import collections
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

import hypothesis  # noqa: E402
from hypothesis import HealthCheck, Phase, given, settings  # noqa: E402

import fuzzing  # noqa: E402


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cases", type=int, default=1000)
    parser.add_argument("--only", default=None, help="targets whose name contains this (e.g. pcd, ply, npz, pose, toml, "
                                                     "generated, detect)")
    parser.add_argument("--seed", type=int, default=None, help="random seed; default: derandomized")
    parser.add_argument("--timeout", type=float, default=20.0, help="seconds before a case counts as a hang")
    parser.add_argument("--show", type=int, default=3, help="example messages per signature")
    parser.add_argument("--keep", type=Path, default=None, help="save failing files into this folder")
    args = parser.parse_args(argv)

    seeds = fuzzing.seed_files()
    targets = {name: fuzzing.mutants(seeds, [name]) for name in seeds}
    targets.update({"generated-toml": fuzzing.toml_documents(), "generated-pose.json": fuzzing.pose_json(),
                    "generated-detect": fuzzing.clouds()})
    names = [n for n in targets if args.only is None or args.only in n]
    if not names:
        parser.error(f"no target name contains {args.only!r} (targets: {', '.join(targets)})")
    reader = fuzzing.Reader(timeout=args.timeout)
    outcomes, failures, by_target = collections.Counter(), collections.defaultdict(list), collections.Counter()
    start = time.perf_counter()

    def campaign(target: str, cases: int):
        @settings(max_examples=cases, deadline=None, database=None, phases=[Phase.generate],
                  derandomize=args.seed is None, suppress_health_check=list(HealthCheck))
        @given(targets[target])
        def run(case):
            name, data = case
            outcome, detail = reader(name, data)
            outcomes[outcome] += 1
            by_target[target] += 1
            if outcome in ("crash", "hang", "death"):
                key = f"{outcome}: {detail.split(': ')[0]}" if outcome == "crash" else f"{outcome} ({name}): {detail}"
                failures[key].append(f"{target}: {detail}")
                if args.keep is not None:
                    args.keep.mkdir(parents=True, exist_ok=True)
                    (args.keep / f"{sum(outcomes.values()):06d}_{name}").write_bytes(data)
            if sum(outcomes.values()) % 1000 == 0:
                print(f"  {sum(outcomes.values())} cases, {time.perf_counter() - start:.0f} s", file=sys.stderr)

        if args.seed is not None:
            run = hypothesis.seed(args.seed)(run)
        run()

    try:
        for i, target in enumerate(names):  # an equal share each (one draw over the targets favours the first)
            campaign(target, args.cases // len(names) + (i < args.cases % len(names)))
    finally:
        reader.close()
    total = sum(outcomes.values())
    print(f"cases run: {total} in {time.perf_counter() - start:.0f} s; by target: "
          + ", ".join(f"{n} {by_target[n]}" for n in names))
    print("outcomes: " + ", ".join(f"{k} {outcomes[k]}" for k in ("ok", "error", "crash", "death", "hang")))
    print(f"distinct failure signatures: {len(failures)}; process deaths: {outcomes['death']}; hangs: {outcomes['hang']}")
    for key, examples in sorted(failures.items(), key=lambda kv: -len(kv[1])):
        print(f"  {len(examples):6d}  {key}")
        for example in examples[:args.show]:
            print(f"          {example[:200]}")
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
