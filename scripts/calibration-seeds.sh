#!/usr/bin/env bash
# The ten-seed table of the default simulated run: for each world seed, the true
# rigid-aligned volumetric RMS after calibration near the plates and over the
# touches' box (mm, from `probecal run --sim --json`'s `volumetric`), and the
# predicted ones (`predicted_accuracy`) where the JSON has them.
#
#   scripts/calibration-seeds.sh [FIRST [LAST]]      (default seeds 1 to 10)
#
# PROBECAL: the binary (default target/release/probecal; build it with
#   cargo build --release --bins).
# OUT: where each seed's run goes (default probecal-runs/seeds); a seed whose
#   touches.jsonl is already there is re-identified from it (probecal identify)
#   instead of collected again, so a changed estimator is measured on the same
#   touches. Extra arguments for identify/run go in PROBECAL_ARGS.
set -euo pipefail
cd "$(dirname "$0")/.."
first=${1:-1}
last=${2:-10}
bin=${PROBECAL:-target/release/probecal}
out=${OUT:-probecal-runs/seeds}
read -r -a extra <<<"${PROBECAL_ARGS:-}"
command -v jq >/dev/null || { echo "calibration-seeds.sh needs jq" >&2; exit 2; }
[ -x "$bin" ] || { echo "no $bin: build it with cargo build --release --bins, or set PROBECAL" >&2; exit 2; }
holdout=$(sed -n 's/^holdout_fraction *= *\([0-9.]*\).*/\1/p' scripts/plans/realistic-step-plate.toml)
printf '%4s  %12s  %12s  %14s  %14s  %s\n' seed true-plates true-box predicted-plates predicted-box verdict
for seed in $(seq "$first" "$last"); do
  dir="$out/seed-$seed"
  mkdir -p "$dir"
  if [ -s "$dir/touches.jsonl" ]; then
    json=$("$bin" identify "$dir/touches.jsonl" --holdout "$holdout" --json "${extra[@]}" 2>"$dir/stderr.txt" || true)
  else
    json=$("$bin" run --sim --world-seed "$seed" --out "$dir" --json "${extra[@]}" 2>"$dir/stderr.txt" || true)
  fi
  if ! jq -e . >/dev/null 2>&1 <<<"$json"; then
    printf '%4s  %s\n' "$seed" "failed: $(tail -n 1 "$dir/stderr.txt")"
    continue
  fi
  jq -r --arg seed "$seed" '
    def vol(n): ((.volumetric.volumes // []) | map(select(.name == n)) | first | .after.rigid.rms) // null;
    def pred(n): ((.predicted_accuracy // []) | map(select(.name == n)) | first | .rms_mm) // null;
    def f: if . == null then "-" else (. * 1000 | round / 1000 | tostring) end;
    [$seed, (vol("plates") | f), (vol("box") | f), (pred("plates") | f), (pred("box") | f), (if .verdict.passed then "passed" else "not passed" end)]
    | @tsv' <<<"$json" | awk -F'\t' '{ printf "%4s  %12s  %12s  %14s  %14s  %s\n", $1, $2, $3, $4, $5, $6 }'
done
