#!/usr/bin/env bash
# The floating box of cases/floating-box-3d.toml (Section 4.1, Table 2) at
# the paper's five Young's moduli, E = 0.1, 0.5, 1, 5, 10 MPa: one run each,
# then `post sweep` (sweep.csv, a Markdown table) and `post chart` (Delta
# against E with the paper's two ratios; the maximum bottom pressure along
# the box per E, Fig. 21).
#
# Usage: bash cases/floating-box-3d.sh OUT [--dp DP] [--end T] [--hold T] [--threads N]
#   OUT          output folder (created; nothing is written into the repository):
#                OUT/cases/E<E>MPa.toml (the case at each modulus), the run folders
#                OUT/E<E>MPa, OUT/sweep.csv, OUT/sweep.md, OUT/pressure_profile.csv,
#                OUT/delta.png, OUT/pressure_profile.png
#   --dp DP      particle spacing (default the case's 0.008; the paper's is 0.002)
#   --end T      end time (s, default the case's 2.0)
#   --hold T     hold the box still until T (s, default the case's hold_until = 0.1; 0: free at once)
#   --threads N  threads of mps-fem (default: all cores)
# The binaries: $MPS_FEM_BIN, else $CARGO_TARGET_DIR/release, else target/release.
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
repo="$(cd "$here/.." && pwd)"
usage() { sed -n '8,17p' "$0" | sed 's/^# \{0,1\}//' >&2; }
out=""
over=()
threads=()
hold=""
while [ $# -gt 0 ]; do
  case "$1" in
    --dp) over+=(--dp "${2:?--dp needs a value}"); shift 2 ;;
    --end) over+=(--end "${2:?--end needs a time}"); shift 2 ;;
    --hold) hold="${2:?--hold needs a time}"; shift 2 ;;
    --threads) threads=(--threads "${2:?--threads needs a number}"); shift 2 ;;
    -h|--help) usage; exit 0 ;;
    -*) echo "error: unknown option '$1'" >&2; usage; exit 2 ;;
    *) [ -z "$out" ] || { echo "error: one output folder only (got '$out' and '$1')" >&2; exit 2; }
       out="$1"; shift ;;
  esac
done
[ -n "$out" ] || { echo "error: give the output folder: bash cases/floating-box-3d.sh runs/box" >&2; exit 2; }
if [ -e "$out/sweep.csv" ] || compgen -G "$out/E*MPa" >/dev/null; then
  echo "error: $out already holds a sweep; give another folder" >&2
  exit 2
fi
bin="${MPS_FEM_BIN:-${CARGO_TARGET_DIR:-$repo/target}/release}"
for p in mps-fem post; do
  [ -x "$bin/$p" ] || { echo "error: $bin/$p missing: cargo build --release -p mps-fem -p post (or set MPS_FEM_BIN)" >&2; exit 2; }
done

case_file="$here/floating-box-3d.toml"
mkdir -p "$out/cases"
runs=()
for e in 0.1 0.5 1 5 10; do
  name="E${e}MPa"
  c="$out/cases/$name.toml"
  # The case with its one youngs_modulus line at this E.
  n=$(grep -c '^youngs_modulus = ' "$case_file")
  [ "$n" = 1 ] || { echo "error: $case_file: expected one youngs_modulus line, found $n" >&2; exit 1; }
  sed "s/^youngs_modulus = .*/youngs_modulus = ${e}e6/" "$case_file" >"$c"
  if [ -n "$hold" ]; then
    grep -q '^hold_until = ' "$c" || { echo "error: $case_file: no hold_until line for --hold" >&2; exit 1; }
    sed -i "s/^hold_until = .*/hold_until = $hold/" "$c"
  fi
  echo "== $name: mps-fem run $c --out $out/$name ${over[*]-}" >&2
  "$bin/mps-fem" run "$c" --out "$out/$name" ${over[@]+"${over[@]}"} ${threads[@]+"${threads[@]}"} --quiet
  runs+=("$out/$name")
done

# The paper's maximum deformation ratios (Section 4.1, as in
# shared/reference/paper_case_parameters.csv, box3d): 0.035 at 0.1 MPa,
# about 0.001 at 10 MPa.
printf 'E_MPa,Delta\n0.1,0.035\n10,0.001\n' >"$out/paper_delta.csv"
"$bin/post" sweep "${runs[@]}" --body box -o "$out/sweep.csv" --profile "$out/pressure_profile.csv" \
  --paper 0.1=0.035 --paper 10=0.001 --quiet | tee "$out/sweep.md"
"$bin/post" chart "$out/sweep.csv" --columns 'Delta_max=this case' \
  --reference "$out/paper_delta.csv:E_MPa,Delta=paper (Section 4.1)" \
  --x-label 'E (Pa)' --y-label 'Delta = delta_max / l' --legend upper-right \
  --title 'Floating box: maximum deformation ratio against Young'"'"'s modulus' \
  -o "$out/delta.png" --quiet
"$bin/post" chart "$out/pressure_profile.csv" \
  --x-label 's along the box from the bow (m)' --y-label 'maximum bottom pressure (Pa)' \
  --legend upper-right --title 'Floating box: maximum bottom pressure along the box (Fig. 21)' \
  -o "$out/pressure_profile.png" --quiet
echo "sweep: $out/sweep.csv, $out/sweep.md; charts: $out/delta.png, $out/pressure_profile.png" >&2
