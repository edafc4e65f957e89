#!/usr/bin/env bash
# Everything on a fresh machine: set up .venv with the test extras (ray: the batch and sim engine tests),
# then run the test suite.
# Installs Debian's chromium and chromium-driver for the browser test when apt is available.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh dev,sim,viz,serve,ros,ray
if command -v apt-get >/dev/null && [ "$(id -u)" = 0 ] && ! command -v chromedriver >/dev/null; then
  apt-get install -y -qq chromium chromium-driver >/dev/null 2>&1 || echo "chromium not installed: the browser test will skip"
fi
.venv/bin/python -m pytest -q "$@"
