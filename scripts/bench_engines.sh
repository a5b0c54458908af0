#!/usr/bin/env bash
# `bite-transfer evaluate` on the local engine and on Ray, alternating, on this machine in one run
# (issue 15, item 4): the wall time of each, and whether Ray's records equal the local engine's
# (every field but the measured plan_time).
#
#     bash scripts/bench_engines.sh [TRIALS [ROUNDS [WORKERS]]]     # default 20 trials, 2 rounds, 2
#
# Ray runs in a loopback-only network namespace (unshare -n, lo up: README "Scale-out on Ray"), a
# local instance of WORKERS CPUs that the CLI starts and stops; its wall time includes that start.
set -euo pipefail
trials="${1:-20}"
rounds="${2:-2}"
workers="${3:-2}"
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
set +u  # (env.sh and the ROS setup scripts it sources read unset variables)
# shellcheck disable=SC1091
source "$root/env.sh" >/dev/null
set -u
out="$(mktemp -d "${TMPDIR:-/tmp}/bench_engines.XXXXXX")"
trap 'rm -rf "$out"' EXIT
echo "bench_engines: $trials trials x the default regimes, $workers workers, $rounds rounds; $(nproc) cores"
for round in $(seq 1 "$rounds"); do
  for engine in local ray; do
    dir="$out/${engine}_$round"
    prefix=()
    if [ "$engine" = ray ]; then prefix=(unshare -n bash -c 'ip link set lo up && exec "$@"' netns); fi
    t0=$(date +%s.%N)
    "${prefix[@]}" python -m bite_transfer_planner.cli.evaluate --trials "$trials" --workers "$workers" \
      --engine "$engine" --no-progress --out "$dir" > "$dir.log" 2>&1 || { tail -20 "$dir.log"; exit 1; }
    t1=$(date +%s.%N)
    printf 'round %s %-5s wall %6.1f s: %s\n' "$round" "$engine" "$(echo "$t1 - $t0" | bc)" "$(grep 'plans in' "$dir.log")"
  done
done
python - "$out" "$rounds" <<'PY'
import json, sys
out, rounds = sys.argv[1], int(sys.argv[2])
def records(name):
    recs = json.load(open(f"{out}/{name}/results.json"))["records"]
    return {(r["trial"], r["regime"]): {k: v for k, v in r.items() if k != "plan_time"} for r in recs}
ref = records("local_1")
same = all(records(f"{e}_{k}") == ref for e in ("local", "ray") for k in range(1, rounds + 1))
print(f"records: {len(ref)} per run; every run's records equal round 1's local ones: {same}")
sys.exit(0 if same else 1)
PY
