#!/usr/bin/env bash
# The flexible KVLCC2-like ship in a solitary wave (Section 4.2), the whole
# pipeline as a user runs it: mps-gen on the STL, beam-props on its
# particles, mps-fem on the case, post for ParaView files (and probes,
# deformation, motions, gauges and their charts).
#
# Usage: bash cases/kvlcc2-solitary/run.sh [--dp DP] [--out DIR] [--end T] [--threads N] [--mass M] [--quick]
#   --dp DP      particle spacing (default 0.05; the paper's is 0.025, about 10^6 particles)
#   --out DIR    output folder (default runs/kvlcc2-solitary): ship.vtu, beam.csv, case.toml
#                and the run folder DIR/run; nothing is written into the repository
#   --end T      end time (s, default the case's 5.0: the crest passes the stern at about 4.3 s)
#   --threads N  threads of mps-fem (default: all cores)
#   --mass M     the beam's mass per length: shell (Eq. 26, the shell at one density) or
#                balanced (each slice the water it displaces at the draft); default balanced
#   --quick      a smoke test: dp 0.1, end 0.1 s (the pipeline test)
# The binaries: $MPS_FEM_BIN, else $CARGO_TARGET_DIR/release, else target/release
# (built with cargo when one is missing).
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
repo="$(cd "$here/../.." && pwd)"
dp=0.05
out=runs/kvlcc2-solitary
end=""
threads=()
mass=balanced
usage() { sed -n '7,17p' "$0" | sed 's/^# \{0,1\}//' >&2; }
while [ $# -gt 0 ]; do
  case "$1" in
    --dp) dp="${2:?--dp needs a value}"; shift 2 ;;
    --out) out="${2:?--out needs a folder}"; shift 2 ;;
    --end) end="${2:?--end needs a time}"; shift 2 ;;
    --threads) threads=(--threads "${2:?--threads needs a number}"); shift 2 ;;
    --mass) mass="${2:?--mass needs shell or balanced}"; shift 2 ;;
    --quick) dp=0.1; end=0.1; shift ;;
    -h|--help) usage; exit 0 ;;
    *) echo "error: unknown option '$1'" >&2; usage; exit 2 ;;
  esac
done
case "$mass" in
  shell) mass_opt=() ;;
  balanced) mass_opt=(--balanced) ;;
  *) echo "error: --mass $mass: use shell or balanced" >&2; exit 2 ;;
esac
# The case's lengths are multiples of 0.1 m: dp must divide 0.1.
if ! awk -v d="$dp" 'BEGIN { n = 0.1 / d; exit !(d > 0 && n >= 1 && (n - int(n + 0.5))^2 < 1e-12) }'; then
  echo "error: --dp $dp: use a spacing that divides 0.1 m (0.1, 0.05, 0.025, 0.02, ...)" >&2
  exit 2
fi
if [ -e "$out/run/summary.json" ]; then
  echo "error: $out already holds a run; give another folder: --out runs/other" >&2
  exit 2
fi

bin="${MPS_FEM_BIN:-${CARGO_TARGET_DIR:-$repo/target}/release}"
for p in mps-gen beam-props mps-fem post; do
  if [ ! -x "$bin/$p" ]; then
    command -v cargo >/dev/null || { echo "error: $bin/$p missing and cargo not found: install Rust (rustup.rs)" >&2; exit 2; }
    (cd "$repo" && cargo build --release -p mps-gen -p beam-props -p mps-fem -p post)
    break
  fi
done

stl="$repo/hulls/kvlcc2-like.stl"
# The hull turned 180 degrees about z (bow towards the piston) and moved so
# that its bow is at x = 5.5 and its keel at z = 0.2 (draft 0.2 in H = 0.4);
# the lattice origin is the tank's min corner (case.toml [tank] min).
place=(--rotate 0 0 180 --translate 8.55 0 0.2 --origin -0.4 -0.75 0)
# Beam nodes: the paper's 113 (112 elements), at most one slice per dp.
nodes=$(awk -v d="$dp" 'BEGIN { n = int(3.05 / d + 1e-9); if (n > 113) n = 113; print n }')
mkdir -p "$out"
cp "$here/case.toml" "$out/case.toml"

echo "== 1/4 mps-gen: hull particles at dp = $dp" >&2
"$bin/mps-gen" "$stl" --dp "$dp" --fill "${place[@]}" -o "$out/ship.vtu"

echo "== 2/4 beam-props: $nodes nodes, density for the 0.2 m draft" >&2
# --draft measures the displacement on the lattice cells inside the hull, so
# the set needs interior particles: below dp = 0.025 the 4 boundary layers
# fill the 0.29 m deep hull, and beam-props reads a filled set of the same
# hull at dp = 0.025 instead (the paper's resolution, same placement).
if awk -v d="$dp" 'BEGIN { exit !(d <= 0.025 + 1e-12) }'; then
  "$bin/beam-props" "$out/ship.vtu" --nodes "$nodes" --draft 0.2 "${mass_opt[@]}" --kinds boundary -o "$out/beam.csv"
else
  "$bin/mps-gen" "$stl" --dp 0.025 --fill "${place[@]}" -q -o - |
    "$bin/beam-props" - --nodes "$nodes" --draft 0.2 "${mass_opt[@]}" --kinds boundary -o "$out/beam.csv"
fi

echo "== 3/4 mps-fem: the case" >&2
run="$out/run"
over=(--dp "$dp")
"$bin/mps-fem" check "$out/case.toml" "${over[@]}"
[ -n "$end" ] && over+=(--end "$end")
"$bin/mps-fem" run "$out/case.toml" --out "$run" "${over[@]}" "${threads[@]}"

echo "== 4/4 post" >&2
"$bin/post" vtk "$run"
# Time series and charts (issue 7: deflection and pressure histories at
# bow, midship and stern). A failure here is reported, not fatal: the run
# and its VTK files are intact.
post_step() {
  "$bin/post" "$@" --quiet || echo "warning: post $1 failed (above); the run and the VTK files are intact" >&2
}
post_step probes "$run"                                   # the case's fluid probes at every frame
post_step gauges "$run" --x 5.0 --y 0.0 --x 4.0 --y 0.0   # the wave 0.5 and 1.5 m ahead of the bow
post_step deformation "$run" --body ship                   # delta_max, Delta = delta_max / l
post_step motions "$run" --body ship
post_step chart "$run/nodes.csv" --where body=ship --columns uz -o "$run/deflection.png" \
  --title "KVLCC2: elastic deflection at bow, midship and stern"
post_step chart "$run/probes.csv" --columns bow,mid,stern -o "$run/pressure.png" \
  --title "KVLCC2: keel pressure at bow, midship and stern"
post_step chart "$run/gauges.csv" -o "$run/gauges.png" --title "Solitary wave ahead of the bow"
post_step chart "$run/deformation.csv" --columns Delta -o "$run/deformation.png" \
  --title "KVLCC2: deformation ratio Delta = delta_max / l"
post_step chart "$run/motions.csv" --columns surge,heave,pitch -o "$run/motions.png" \
  --title "KVLCC2: rigid-body motions"

echo
echo "output folder:  $out (ship.vtu, beam.csv, case.toml)"
echo "run folder:     $run (summary.json, bodies.csv, nodes.csv, probes.csv, log.txt, frames/)"
for f in "$run"/*.pvd; do
  [ -e "$f" ] && echo "ParaView file:  $f"
done
charts=$(find "$run" -maxdepth 2 \( -name '*.svg' -o -name '*.png' -o -name '*.html' \) 2>/dev/null | sort)
if [ -n "$charts" ]; then
  printf 'chart:          %s\n' $charts
else
  echo "charts:         none (see the warnings above; nodes.csv and probes.csv hold the histories)"
fi
