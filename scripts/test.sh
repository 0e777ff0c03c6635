#!/usr/bin/env bash
# Sets everything up (scripts/setup.sh) and runs the whole test suite:
# the Rust kernels' tests, then the Python end-to-end tests.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
cargo test --workspace --profile test-opt --exclude interlace-py
# one pytest worker per CPU (pytest-xdist); `-n 0` after it runs them in this process
.venv/bin/python -m pytest -q -n auto "$@"
