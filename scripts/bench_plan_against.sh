#!/usr/bin/env bash
# The planner's end-to-end benchmark of an older commit next to this tree's, on the same machine in
# one run (issue 15: "2x faster than today's main", measured from a git worktree of the old commit):
#
#     bash scripts/bench_plan_against.sh 6cfb650 [ROUNDS [SEEDS]]     # (env.sh sourced)
#
# The old commit's planner runs from a worktree (its Python packages first on PYTHONPATH; the
# messages, meshes and the installed workspace are this tree's), with the benchmark module it had
# then (bite_transfer_planner.bench_plan before the restructure, bench.plan after); the rounds
# alternate old and new so that a drift of the machine's load falls on both.  Each prints the
# median and p95 of the end-to-end ce plans (the four carrot presets x SEEDS seeds, default 20) and
# the stages; at the end, the ratios old / new of each round's median and p95.
set -euo pipefail
commit="${1:?usage: bench_plan_against.sh COMMIT [ROUNDS [SEEDS]]}"
rounds="${2:-2}"
seeds="${3:-20}"
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
tree="$(mktemp -d "${TMPDIR:-/tmp}/bench_plan_against.XXXXXX")"
cleanup() { git -C "$root" worktree remove --force "$tree" >/dev/null 2>&1 || rm -rf "$tree"; }
trap cleanup EXIT
git -C "$root" worktree add --detach --quiet "$tree" "$commit"
path=""
for pkg in "$tree"/ros2_ws/src/*/; do
  name="$(basename "$pkg")"
  if [ -d "$pkg/$name" ]; then path="$path:$pkg"; fi
done
if [ -f "$tree/ros2_ws/src/bite_transfer_planner/bite_transfer_planner/bench/plan.py" ]; then
  old_module=bite_transfer_planner.bench.plan
else
  old_module=bite_transfer_planner.bench_plan
fi
echo "== $(nproc) cores; old: $(git -C "$root" log -1 --format='%h %ad' --date=short "$commit"), new: $(git -C "$root" log -1 --format='%h' HEAD) plus the work tree"
log="$tree.log"
for r in $(seq 1 "$rounds"); do
  echo "== round $r: old ($commit, $old_module)"
  # (the old benchmark's memory figure runs this tree's CLI: its line, or its failure, is not shown)
  (cd "$tree" && PYTHONPATH="${path#:}:${PYTHONPATH:-}" python -m "$old_module" --seeds "$seeds" 2>/dev/null || true) \
    | grep -v "^peak resident" | tee -a "$log"
  echo "== round $r: new"
  (cd "$root" && python -m bite_transfer_planner.bench.plan --seeds "$seeds" 2>/dev/null) | tee -a "$log"
done
# each round printed the old, then the new "median M ms   p95 P ms" line
python3 - "$log" <<'PY'
import re, statistics, sys
m = [tuple(map(float, x)) for x in re.findall(r"median (\d+) ms +p95 (\d+) ms", open(sys.argv[1]).read())]
pairs = list(zip(m[0::2], m[1::2]))
med = [o[0] / n[0] for o, n in pairs]
p95 = [o[1] / n[1] for o, n in pairs]
print("== old / new per round: median " + " ".join(f"{x:.2f}" for x in med) + "   p95 " + " ".join(f"{x:.2f}" for x in p95))
print(f"== median of the rounds' ratios: median {statistics.median(med):.2f}x, p95 {statistics.median(p95):.2f}x")
PY
rm -f "$log"
