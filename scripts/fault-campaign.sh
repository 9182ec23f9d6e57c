#!/usr/bin/env bash
# The whole fault campaign of the lossy-line defects (a subset runs in CI as
# `cargo test --test it robust::`): for each fault and world seed, `puma-mock`
# on a pseudo-terminal at --time-scale 0 and `probecal collect` of the
# edge-search plan at 10 touches a plane (30 touches), with the wall time of
# each run. A run passes when it completes (exit 0), its log holds every index
# 0–29 exactly once (probecal's reader refuses an index used twice), and no
# recorded touch is corrupt: its joints put through the controller's own model
# (the nominal PUMA 560 with the plan's TOOL, `probecal fk`) land on its
# recorded location to the print resolution (0.01 mm, of the log and of fk's
# output) plus what the joints' 0.001° print resolution moves it. Motions executed twice are counted by the
# in-process test (it can look inside the mock); here a doubled probing step
# would show as a touch off its plate or a failed run.
#
#   scripts/fault-campaign.sh                 # seeds 1–10, the three faults
#   SEEDS="5 52 53" scripts/fault-campaign.sh
#   BIN=/tmp/old scripts/fault-campaign.sh    # other builds (default target/release)
#   STRATEGY=guarded scripts/fault-campaign.sh  # the same plan probed another way
#                                               # (its [reaction] defaults)
#
# Prints one line a run and, per fault, the median and worst wall time.
set -euo pipefail
cd "$(dirname "$0")/.."
BIN=${BIN:-target/release}
SEEDS=${SEEDS:-"1 2 3 4 5 6 7 8 9 10"}
FAULTS=${FAULTS:-"--drop-rate=0.005 --drop-rate=0.01 --garble-rate=0.005"}
if [ ! -x "$BIN/probecal" ] || [ ! -x "$BIN/puma-mock" ]; then
    cargo build --release --locked --bins --workspace
fi
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
plan=$work/plan.toml
STRATEGY=${STRATEGY:-edge-search}
sed -e 's/^touches_per_plane = .*/touches_per_plane = 10/' -e "s/^strategy = .*/strategy = \"$STRATEGY\"/" scripts/plans/edge-search-three-planes.toml > "$plan"
failed=0
for fault in $FAULTS; do
    times=()
    for seed in $SEEDS; do
        out=$work/$seed${fault//[^a-z0-9]/}.jsonl
        "$BIN/puma-mock" --scenario mocks/scenarios/thesis-small.toml --seed "$seed" --time-scale 0 "$fault" > "$work/port" 2> "$work/mock.err" &
        mock=$!
        # The mock prints its port once it listens (seconds on a loaded machine).
        for _ in $(seq 300); do [ -s "$work/port" ] && break; sleep 0.1; done
        port=$(head -1 "$work/port")
        # No port: the mock did not start (once in 60 runs, cause unseen): say why.
        [ -n "$port" ] || { echo "puma-mock gave no port within 30 s:"; cat "$work/mock.err"; } >&2
        start=$(date +%s.%N)
        set +e
        "$BIN/probecal" collect --port "$port" --plan "$plan" --out "$out" --power-on > "$work/out" 2> "$work/err"
        code=$?
        set -e
        wall=$(echo "$(date +%s.%N) - $start" | bc)
        kill "$mock" 2> /dev/null || true
        wait "$mock" 2> /dev/null || true
        times+=("$wall")
        verdict=$(python3 - "$out" "$BIN/probecal" "$code" <<'EOF'
import json, math, subprocess, sys
path, probecal, code = sys.argv[1], sys.argv[2], int(sys.argv[3])
lines = [json.loads(l) for l in open(path) if l.strip()]
plan = lines[0]["plan"]
tool = plan.get("tool")  # None: the scenario's TOOL, the probe model's
records = lines[1:]
# A failure record with "redraw" is an attempt drawn again, not a use of its
# index (protocols/touch-log.md): the index's touch or failure follows it.
indices = [r["index"] for r in records if "redraw" not in r]
problems = []
if code != 0:
    problems.append(f"exit {code}")
if sorted(indices) != list(range(30)):
    problems.append(f"indices {indices}")
worst = 0.0
for r in records:
    if r["kind"] != "touch":
        continue
    q = r["joints_deg"]
    def fk(q):
        extra = ["--tool", ",".join(map(str, tool))] if tool else []
        o = subprocess.run([probecal, "fk", *map(str, q), *extra], capture_output=True, text=True, check=True)
        return [float(v) for v in o.stdout.split("\n")[1].split()[:3]]
    at = fk(q)
    # The rounding of the recorded location and of fk's own print (0.005 mm
    # each axis, each), and what 0.0005° (half the joints' print step) on each
    # joint moves the centre: a 0.05° step's move over 100, so that fk's
    # rounding hardly enters it.
    slack = 2 * 0.005 * math.sqrt(3)
    for k in range(6):
        dq = list(q); dq[k] += 0.05
        slack += math.dist(fk(dq), at) / 100
    d = math.dist(at, r["location"][:3])
    worst = max(worst, d)
    if d > slack:
        problems.append(f"touch {r['index']}: joints are {d:.3f} mm from the location")
print(("FAIL " + "; ".join(problems)) if problems else f"ok (worst joints-to-location {worst:.3f} mm)")
EOF
)
        case $verdict in FAIL*) failed=1 ;; esac
        printf '%-20s seed %-3s %7.1f s  %s  %s\n' "$fault" "$seed" "$wall" "$verdict" "$(tail -1 "$work/err")"
        # A run that stopped: the error probecal gave.
        case $verdict in FAIL*) grep -m1 '^error' "$work/err" | cut -c1-400 || true ;; esac
    done
    printf '%s\n' "${times[@]}" | sort -g | awk -v f="$fault" '{t[NR]=$1} END {m = (NR % 2) ? t[(NR+1)/2] : (t[NR/2]+t[NR/2+1])/2; printf "%-20s median %.1f s, worst %.1f s over %d seeds\n", f, m, t[NR], NR}'
done
exit $failed
