#!/usr/bin/env bash
# The README's main job: builds the toolchain, runs the default case (the 2D
# dam break of Koshizuka & Oka) and writes ParaView files from it.
# Usage: bash cases/main-job.sh [RUN_DIR]   (default runs/dam-break-2d)
set -euo pipefail
cd "$(dirname "$0")/.."
command -v cargo >/dev/null || { echo "error: cargo not found: install Rust (rustup.rs)" >&2; exit 2; }
out="${1:-runs/dam-break-2d}"
cargo build --release --workspace
bin="${CARGO_TARGET_DIR:-target}/release"
if [ -e "$out/summary.json" ]; then
  echo "error: $out already holds a run; give another folder: bash cases/main-job.sh runs/other" >&2
  exit 2
fi
"$bin/mps-fem" check cases/dam-break-2d.toml
"$bin/mps-fem" run cases/dam-break-2d.toml --out "$out"
"$bin/post" vtk "$out"
echo
echo "run folder:     $out (summary.json, probes.csv, log.txt, frames/)"
echo "ParaView files: $out/fluid.pvd (open it; colour by pressure, threshold kind = 0 for the water)"
