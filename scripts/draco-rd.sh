#!/usr/bin/env bash
# Draco's real encoder (DracoPy from PyPI) against our archives on the same inputs and
# measures: rate–distortion CSV under target/draco-rd/ (see scripts/draco_rd.py).
set -euo pipefail
cd "$(dirname "$0")/.."
data=${DATA:-../shared/data}
out=${OUT:-target/draco-rd}
venv=target/draco-venv
[ -x "$venv/bin/python" ] || python3 -m venv "$venv"
"$venv/bin/python" -c "import DracoPy, numpy" 2>/dev/null || "$venv/bin/pip" install -q DracoPy==2.2.0 numpy
cargo build --release -q -p cas-bench -p cas-server
"$venv/bin/python" scripts/draco_rd.py --out "$out" "$@" \
  "$data/meshes/bunny.obj" "$data/meshes/armadillo.obj" "$data/lidar/lion-takanawa.copc.laz"
