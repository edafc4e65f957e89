#!/usr/bin/env bash
# Everything on a fresh machine: set up .venv, render a synthetic tabletop, detect grasps on it.
# Writes demo/tabletop.npy, demo/camera2world.txt, demo/grasps.json (+ view.html, view.png).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh sim,viz
.venv/bin/normalgrasp demo -o demo "$@"
