#!/usr/bin/env bash
# The ablation of issue 6 and the figures of issue 3: 18 YCB objects x 10 trials, seed 0.
# Writes results/<name>/{results.json,report.md,success_rate.png} and prints one line per run.
set -euo pipefail
cd "$(dirname "$0")/.."
out=${1:-results}
run() { name=$1; shift; normalgrasp sim --trials 10 --seed 0 -o "$out/$name" --quiet "$@"; \
        python -c "import json,sys; s=json.load(open('$out/$name/results.json'))['summary']; print(f\"$name: {s['successes']}/{s['trials']} = {100*s['rate']:.0f}%\")"; }
run partial_default --mode partial
run complete --mode complete
run multiview --mode multiview
run random --mode partial --planner random
run partial_thesis --mode partial --config benchmarks/configs/thesis.toml
run partial_thesis_cone --mode partial --config benchmarks/configs/thesis_cone.toml
run partial_all --mode partial --config benchmarks/configs/all.toml
