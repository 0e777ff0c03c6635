#!/usr/bin/env bash
# Sets everything up (scripts/setup.sh) and runs the main job on a shipped example.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
example=${1:-examples/trefoil.json}
out=${2:-out/$(basename "$example" .json)}
.venv/bin/interlace run "$example" --out "$out"
echo "demo: results in $out: result.json, report.md, meshes/ (GLB upright, Rhino .3dm, PLY per stage and final), figures/, fabrication/ (1:1 DXF cut files, SVG sheets, cut_list.csv)"
