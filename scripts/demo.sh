#!/usr/bin/env bash
# The demo (`make demo`): plan a bite for the vertical carrot with comfort+efficiency and with
# the fixed-pose baseline, print both plans' costs, and write their JSON and PNG files; then
# show the control loops (admittance filter, trajectory follower) as a picture.
set -euo pipefail
out="${1:-demo_out}"
mkdir -p "$out"
echo "== goal sampling (N=150, K=15): $out/sample_vertical.{json,png}"
bite-transfer sample --food carrot --preset vertical --n 150 --k 15 --seed 0 \
  --json "$out/sample_vertical.json" --png "$out/sample_vertical.png"
for method in ce fixed; do
  echo "== plan, method $method: $out/plan_vertical_$method.{json,png}"
  bite-transfer plan --food carrot --preset vertical --method "$method" --seed 0 \
    --json "$out/plan_vertical_$method.json" --png "$out/plan_vertical_$method.png"
done
echo "== multi-bite, method ce: $out/bites_vertical_ce.{json,png}"
bite-transfer plan --food carrot --preset vertical --method ce --seed 0 --bites \
  --json "$out/bites_vertical_ce.json" --png "$out/bites_vertical_ce.png"
echo "== control loops (admittance filter, trajectory follower on the ce plan): $out/control_loops.png"
python -m bite_transfer_control.render --plan "$out/plan_vertical_ce.json" --out "$out/control_loops.png"
python - "$out" <<'PY'
import json, sys
out = sys.argv[1]
print("\n== the two plans (total: under the comfort+efficiency cost with Table II weights)")
print(f"{'method':8s} {'J_C (comfort)':>14s} {'J_E (efficiency)':>17s} {'distance [m]':>13s} {'total (ce)':>11s}")
for m in ("ce", "fixed"):
    p = json.load(open(f"{out}/plan_vertical_{m}.json"))["plan"]
    print(f"{m:8s} {p['comfort_cost']:14.3f} {p['efficiency_cost']:17.3f} {p['distance_cost']:13.3f} "
          f"{p['total_cost_under_ce']:11.3f}")
PY
echo "pictures: $out/*.png"
