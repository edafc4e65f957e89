#!/usr/bin/env bash
# The simulated ablation: 18 YCB objects x 10 trials, seed 0, for each gripper in GRIPPERS.
# Writes results/<gripper>/<run>/{results.json,report.md,success_rate.png} and prints one line
# per run; `python benchmarks/ablation_table.py results` turns them into tables.
#
#   bash benchmarks/run_sim_ablation.sh [results]
#   GRIPPERS=short RUNS="partial_default complete" bash benchmarks/run_sim_ablation.sh results
#   SIM_ARGS="--only 025_mug --trials 1" bash benchmarks/run_sim_ablation.sh /tmp/smoke   # a quick check
#
# GRIPPERS: gripper presets (default "thesis short"). RUNS: the runs below (default all but the
# two marked opt-in). SIM_ARGS: extra `normalgrasp sim` flags appended to every run.
#
#   partial_default             one depth view, the default detector, strict contact rule
#   complete, multiview         the whole object surface; three views fused by a TSDF
#   random                      the random planner on one view
#   partial_thesis              the thesis method with nothing added (--config thesis)
#   partial_attempts3           the default detector's top 3 grasps executed in turn
#   partial_no_<addition>       the default with one addition off: benchmarks/configs/no_<addition>.toml
#   partial_tolerant            the default under the tolerant contact rule (sessions 1-4)
#   partial_thesis_cone (opt-in)  the thesis method + an approach cone: configs/thesis_cone.toml
#   partial_all (opt-in)          the default + the approach cone: configs/all.toml
#   partial_pad_first (opt-in)    the fingers' sweep tolerance 1 mm instead of 2: configs/pad_first.toml
set -euo pipefail
cd "$(dirname "$0")/.."
out=${1:-results}
grippers=${GRIPPERS:-thesis short}
ablations="no_margins no_hidden no_palm_hidden no_depth_search no_robustness no_holding no_spread no_guess_discount no_walls no_join no_tip_margin no_shells"
all_runs="partial_default complete multiview random partial_thesis partial_attempts3"
for a in $ablations; do all_runs="$all_runs partial_$a"; done
all_runs="$all_runs partial_tolerant"
runs=${RUNS:-$all_runs}

flags() {  # the `normalgrasp sim` flags of run $1; fails for an unknown run or a missing config
  case $1 in
    partial_default) echo --mode partial ;;
    complete) echo --mode complete ;;
    multiview) echo --mode multiview ;;
    random) echo --mode partial --planner random ;;
    partial_thesis) echo --mode partial --config thesis ;;
    partial_attempts3) echo --mode partial --attempts 3 ;;
    partial_tolerant) echo --mode partial --contact-rule tolerant ;;
    partial_no_*|partial_thesis_cone|partial_all|partial_pad_first)
      config=benchmarks/configs/${1#partial_}.toml
      [[ -f $config ]] || return 1
      echo --mode partial --config "$config" ;;
    *) return 1 ;;
  esac
}

for name in $runs; do  # every run and gripper checked before the first run starts
  flags "$name" >/dev/null || { echo "unknown run '$name' (known: $all_runs partial_thesis_cone partial_all partial_pad_first)" >&2; exit 2; }
done
for gripper in $grippers; do
  python - "$gripper" <<'EOF' || exit 2
import sys
from normalgrasp.errors import ConfigError
from normalgrasp.gripper import load_gripper
try:
    load_gripper(sys.argv[1])
except ConfigError as exc:
    sys.exit(f"GRIPPERS: {exc}")
EOF
done
for gripper in $grippers; do
  for name in $runs; do
    dir=$out/$gripper/$name
    # shellcheck disable=SC2046,SC2086  # flags and SIM_ARGS are lists of words
    normalgrasp sim --trials 10 --seed 0 --gripper "$gripper" -o "$dir" --quiet $(flags "$name") ${SIM_ARGS:-}
    python -c "import json, sys; s = json.load(open(sys.argv[1]))['summary']; \
print(f\"{sys.argv[2]}: {s['successes']}/{s['trials']} = {100 * s['rate']:.0f}%\")" "$dir/results.json" "$gripper/$name"
  done
done
