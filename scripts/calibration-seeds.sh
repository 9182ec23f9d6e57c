#!/usr/bin/env bash
# The ten-seed table of the default simulated run: for each world seed, the true
# rigid-aligned volumetric RMS after calibration near the plates and over the
# touches' box (mm, from `probecal run --sim --json`'s `volumetric`), the
# predicted ones (`predicted_accuracy`'s `rms_mm`) and the 95 % bound near the
# plates the verdict reads (`rms_bound_mm`).
#
#   scripts/calibration-seeds.sh [FIRST [LAST]]      (default seeds 1 to 10)
#
# PROBECAL: the binary (default target/release/probecal; build it with
#   cargo build --release --bins).
# OUT: where each seed's run goes (default probecal-runs/seeds); a seed whose
#   touches.jsonl is already there is re-identified from it (probecal identify)
#   instead of collected again, so a changed estimator is measured on the same
#   touches (with the log's own hold-out; a `--plan FILE` in PROBECAL_ARGS is
#   the collection's and is not passed to identify, which reads the plan from
#   the log). Extra arguments for identify/run go in PROBECAL_ARGS.
set -euo pipefail
cd "$(dirname "$0")/.."
first=${1:-1}
last=${2:-10}
bin=${PROBECAL:-target/release/probecal}
out=${OUT:-probecal-runs/seeds}
read -r -a extra <<<"${PROBECAL_ARGS:-}"
command -v jq >/dev/null || { echo "calibration-seeds.sh needs jq" >&2; exit 2; }
[ -x "$bin" ] || { echo "no $bin: build it with cargo build --release --bins, or set PROBECAL" >&2; exit 2; }
# identify's arguments: PROBECAL_ARGS without a --plan and its file.
ident=()
skip=0
for a in "${extra[@]}"; do
  if [ "$skip" = 1 ]; then skip=0; continue; fi
  case "$a" in
    --plan) skip=1 ;;
    --plan=*) ;;
    *) ident+=("$a") ;;
  esac
done
printf '%4s  %12s  %12s  %14s  %14s  %14s  %s\n' seed true-plates true-box predicted-plates predicted-box bound-plates verdict
for seed in $(seq "$first" "$last"); do
  dir="$out/seed-$seed"
  mkdir -p "$dir"
  if [ -s "$dir/touches.jsonl" ]; then
    holdout=$(head -n 1 "$dir/touches.jsonl" | jq -r '.plan.holdout_fraction // (1/3)')
    json=$("$bin" identify "$dir/touches.jsonl" --holdout "$holdout" --json ${ident[@]+"${ident[@]}"} 2>"$dir/stderr.txt" || true)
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
    def bound(n): ((.predicted_accuracy // []) | map(select(.name == n)) | first | .rms_bound_mm) // null;
    def f: if . == null then "-" else (. * 1000 | round / 1000 | tostring) end;
    [$seed, (vol("plates") | f), (vol("box") | f), (pred("plates") | f), (pred("box") | f), (bound("plates") | f), (if .verdict.passed then "passed" else "not passed" end)]
    | @tsv' <<<"$json" | awk -F'\t' '{ printf "%4s  %12s  %12s  %14s  %14s  %14s  %s\n", $1, $2, $3, $4, $5, $6, $7 }'
done
