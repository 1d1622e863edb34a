#!/usr/bin/env bash
# Side-by-side synthesis benchmark: the Rust synthesis (release) and the cvxpy reference on the same
# problem, alternating, N runs each. Prints wall times and the ratio of medians.
#   tools/bench_synthesis.sh [N] [problem.json]
# The reference's solver: DSAS_REFERENCE_SOLVER=clarabel (default, the solver of the Rust side) or sdpa.
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
n=${1:-3}
problem=${2:-$root/tools/default_problem.json}
py=${DSAS_PYTHON:-$root/.venv/bin/python}
solver=${DSAS_REFERENCE_SOLVER:-clarabel}
cargo build --release -q -p dsas-control --example synth --manifest-path "$root/Cargo.toml"
rs=() ; cv=()
for i in $(seq "$n"); do
  t0=$EPOCHREALTIME; "$root/target/release/examples/synth" "$problem" > /tmp/dsas-bench-rs.json; t1=$EPOCHREALTIME
  rs+=("$(awk -v a="$t0" -v b="$t1" 'BEGIN{printf "%.3f", b-a}')")
  t0=$EPOCHREALTIME; "$py" "$root/tools/theorem1_cvxpy.py" synth --solver "$solver" --problem "$problem" > /tmp/dsas-bench-py.json; t1=$EPOCHREALTIME
  cv+=("$(awk -v a="$t0" -v b="$t1" 'BEGIN{printf "%.3f", b-a}')")
  echo "run $i: rust ${rs[-1]} s, cvxpy ($solver) ${cv[-1]} s"
done
python3 - "$n" "${rs[@]}" "${cv[@]}" <<'PY'
import json, statistics, sys
n = int(sys.argv[1]); rs = list(map(float, sys.argv[2:2 + n])); cv = list(map(float, sys.argv[2 + n:]))
g = json.load(open('/tmp/dsas-bench-rs.json')); p = json.load(open('/tmp/dsas-bench-py.json'))
print(f"rust : median {statistics.median(rs):.2f} s over {n} runs, gamma {g['gamma']:.6e}, tau_1 {g['tau1']}, "
      f"{g['solver']['problemsSolved']} conic problems")
print(f"cvxpy ({p['solver']}): median {statistics.median(cv):.2f} s over {n} runs, gamma {p['gamma']:.6e}, tau_1 {p['tau1']}, "
      f"{p['problemsSolved']} conic problems")
print(f"ratio cvxpy/rust: {statistics.median(cv) / statistics.median(rs):.2f}x")
PY
