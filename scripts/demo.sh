#!/usr/bin/env bash
# The demo (`make demo`): the whole graph feeds a simulated person.  `bite-transfer demo` brings up the
# feeding graph (fake_hardware, food_perception, mouth_tracker, planner, trajectory_follower,
# admittance_controller, ft_compensator, watchdog, feeding_coordinator) as separate processes, feeds a
# carrot that takes several bites with the head moving slowly, prints each stage, writes summary.json
# and the pictures (a PNG per bite, the contact force, camera frames with the mouth and the food) to
# the output folder, and stops the graph.  Then the planner alone: the goal sampler and the ce and
# fixed-pose plans for the vertical carrot (JSON and PNG).
set -euo pipefail
out="${1:-demo_out}"
mkdir -p "$out"
export ROS_DOMAIN_ID="${ROS_DOMAIN_ID:-$(( 1 + $$ % 100 ))}"
echo "== the feeding demo (ROS_DOMAIN_ID $ROS_DOMAIN_ID): $out/feeding/"
# shellcheck disable=SC2086  # DEMO_ARGS: more options for `bite-transfer demo`, e.g. "--food celery"
feeding=0
bite-transfer demo --out "$out/feeding" ${DEMO_ARGS:-} || feeding=$?
if [ "$feeding" != 0 ]; then
  # the goal ended early (the summary says how and why; the arm stopped): on two cores the side camera
  # can lose the mouth behind the fork, and the follower then stops the bite, as it must
  echo "== the feeding goal did not succeed (exit $feeding): see $out/feeding/summary.json"
fi
echo "== goal sampling (N=150, K=15): $out/sample_vertical.{json,png}"
bite-transfer sample --food carrot --preset vertical --n 150 --k 15 --seed 0 \
  --json "$out/sample_vertical.json" --png "$out/sample_vertical.png"
for method in ce fixed; do
  echo "== plan, method $method: $out/plan_vertical_$method.{json,png}"
  bite-transfer plan --food carrot --preset vertical --method "$method" --seed 0 \
    --json "$out/plan_vertical_$method.json" --png "$out/plan_vertical_$method.png"
done
echo "pictures: $out/feeding/*.png $out/*.png"
