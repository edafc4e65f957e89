#!/usr/bin/env bash
# Set up a virtual environment in .venv with normalgrasp and the given extras (default: sim,viz),
# then compile the numba kernels once (normalgrasp warmup), so that the first detect does not.
# Installs Open3D's system library (libusb-1.0-0) on Debian/Ubuntu when it is missing.
set -euo pipefail
cd "$(dirname "$0")/.."
extras="${1:-sim,viz}"
if command -v dpkg >/dev/null && ! dpkg -s libusb-1.0-0 >/dev/null 2>&1; then
  if [ "$(id -u)" = 0 ]; then apt-get update -qq && apt-get install -y -qq libusb-1.0-0 libgomp1 >/dev/null
  else sudo apt-get update -qq && sudo apt-get install -y -qq libusb-1.0-0 libgomp1 >/dev/null; fi
fi
[ -x .venv/bin/python ] || python3 -m venv .venv
.venv/bin/python -m pip install -q --upgrade pip >/dev/null
.venv/bin/python -m pip install -q -e ".[${extras}]"
.venv/bin/normalgrasp warmup
