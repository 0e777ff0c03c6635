#!/usr/bin/env bash
# Sets up everything interlace needs on a Debian machine (root or sudo): Ipopt and
# build tools from Debian, a virtualenv in .venv, and the package built in release
# mode. Idempotent: a second run reuses what is there and rebuilds only what changed.
set -euo pipefail
cd "$(dirname "$0")/.."

need_apt=()
pkg-config --exists ipopt 2>/dev/null || need_apt+=(coinor-libipopt-dev liblapack-dev libblas-dev pkg-config)
command -v cc >/dev/null || need_apt+=(build-essential)
if ((${#need_apt[@]})); then
    SUDO=""; [ "$(id -u)" = 0 ] || SUDO="sudo"
    echo "setup: installing Debian packages: ${need_apt[*]}"
    $SUDO apt-get update -qq
    DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq "${need_apt[@]}" >/dev/null
fi

if ! command -v cargo >/dev/null; then
    echo "setup: cargo (Rust) is required; install it with rustup" >&2
    exit 1
fi

PY=${PYTHON:-python3}
[ -x .venv/bin/python ] || "$PY" -m venv .venv
export VIRTUAL_ENV="$PWD/.venv"
export PATH="$VIRTUAL_ENV/bin:$PATH"
python -m pip install -q --disable-pip-version-check -U pip "maturin>=1.7,<2"
maturin develop --release --extras test -q
python -c "import interlace, sys; print('setup: interlace', interlace.__version__, 'ready in', sys.prefix)"
