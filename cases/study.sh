#!/usr/bin/env bash
# Speed against accuracy (issue 8): the four studies of cases/README.md in
# one command, each with `mps-fem study` into OUT/<study>/ (study.csv,
# study.png, a run folder per run), the Markdown tables on stdout.
# Usage: bash cases/study.sh OUT [--quick] [--update]
#   --quick: the cheap points only (dam break, plate, solitary wave at
#   their two coarsest dp, the wedge at 0.01): about 2 CPU-minutes.
#   --update: also copy each study.png to cases/study/<study>.png (the
#   charts cases/README.md shows).
# Without it the wedge also runs at 0.008 (about 2-4 minutes on 1 thread);
# the paper's dp 0.004 (about 15 minutes) only with STUDY_WEDGE_FINE=1, and
# the solitary wave at dp 0.01 (about 3.5 minutes) only with
# STUDY_SOLITARY_FINE=1 (STUDY_FINE=1: both).
# Binaries: $MPS_FEM_BIN (a folder holding mps-fem and post), else
# $CARGO_TARGET_DIR/release or target/release. Runs use $STUDY_THREADS
# threads (default 1: wall times comparable across the table), niced.
set -uo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
out="${1:?usage: bash cases/study.sh OUT [--quick] [--update]}"
shift
quick=""
update=""
for a in "$@"; do
  case "$a" in
    --quick) quick="--quick" ;;
    --update) update=1 ;;
    *) echo "error: $a: give --quick or --update" >&2; exit 2 ;;
  esac
done
bin="${MPS_FEM_BIN:-${CARGO_TARGET_DIR:-$here/../target}/release}"
exe="$bin/mps-fem"
[ -x "$exe" ] && [ -x "$bin/post" ] || {
  echo "error: no mps-fem and post in $bin: cargo build --release -p mps-fem -p post, or set MPS_FEM_BIN" >&2
  exit 2
}
threads="${STUDY_THREADS:-1}"
failed=0

# study NAME CASE TITLE ARGS...: one study, its table under a heading.
study() {
  local name="$1" case="$2" title="$3"
  shift 3
  echo "### $title"
  echo
  echo "\`mps-fem study cases/$case --out OUT/$name $*\`"
  echo
  if ! nice -n 10 "$exe" study "$here/$case" --out "$out/$name" --threads "$threads" "$@"; then
    failed=$((failed + 1))
  fi
  if [ -n "$update" ] && [ -e "$out/$name/study.png" ]; then
    mkdir -p "$here/study"
    cp "$out/$name/study.png" "$here/study/$name.png"
  fi
  echo
}

if [ "$quick" = "--quick" ]; then
  db="0.0073,0.00487"; plate="0.04,0.02"; sw="0.04,0.02"; wedge="0.01"
else
  db="0.0073,0.00487,0.00365"; plate="0.04,0.025,0.02"; sw="0.04,0.02"; wedge="0.01,0.008"
fi
[ "${STUDY_WEDGE_FINE:-${STUDY_FINE:-0}}" = 1 ] && wedge="$wedge,0.004"
[ "${STUDY_SOLITARY_FINE:-${STUDY_FINE:-0}}" = 1 ] && sw="$sw,0.01"

study dam-break dam-break-2d.toml "2D dam break: surge front (Koshizuka & Oka 1996)" --dp "$db"
study dam-break-tol dam-break-2d.toml "2D dam break: PPE tolerance at L/dp = 30" --dp 0.00487 --ppe-tolerance 1e-7,1e-5,1e-3
[ "$quick" = "--quick" ] || study dam-break-courant dam-break-2d.toml "2D dam break: Courant number and PPE tolerance at L/dp = 40" --ppe-tolerance 1e-7,1e-4 --courant 0.2,0.3,0.5
study plate hydrostatic-plate.toml "Hydrostatic plate: mid-span deflection and pressure" --dp "$plate"
study wedge wedge.toml "Elastic wedge: Table 1 peak pressures" --dp "$wedge"
study solitary solitary-wave.toml "Solitary wave: crest at 1 m and at 5.5 m" --dp "$sw"

echo "charts: $out/*/study.png"
[ "$failed" -eq 0 ] || { echo "error: $failed studies had failed runs or no chart" >&2; exit 1; }
