#!/usr/bin/env bash
# Containerised end-to-end test (issue 5): one dsas-server container and eight simulator containers
# (deploy/compose.yaml, with tests/containers/compose.e2e.yaml on top) on a compose network, each
# simulator running the paper's three scenarios through the server's Step stream. Two Theorem 1 designs
# are in play (A for sim1-sim4, B for sim5-sim8; one tau_1 candidate each, so each solves in about half the
# time of the default design, which tries three and keeps A's).
# It checks
#   - the server synthesised exactly once per distinct gain set (dsas_syntheses_total == 2, no failure)
#     although eight clients asked at once, and its gain set equals a synthesis on the host,
#   - after `docker kill` of the server mid-run, the simulators kept driving (driver-only torque),
#     reconnected to a new server container started on the same store volume, reported the outage
#     (controller_outage_steps > 0, controller_reconnects >= 1) and finished with exit 0 and every summary,
#   - the new server answered from its store: no synthesis after the restart (dsas_syntheses_total == 0),
#     also for a client that asks after the restart.
#
#   tests/containers/e2e.sh            # uses the binaries in target/debug (cargo build --workspace)
#
# Environment: DSAS_E2E_BIN_DIR (default target/debug: dsas-server and dsas), DSAS_E2E_TIMEOUT (the
# whole run, s, default 600), DSAS_E2E_REALTIME (pace of the simulators, default 8, an upper bound: the
# 90 + 55 + 80 s of simulated driving would take 28 s, but CPU-bound on 2 cores they reach 3-4x; at the
# pace, the 2-4 s server replacement must stay within the 90 s wind gust), DSAS_E2E_BASE_IMAGE (default
# dsas-base:bookworm, made by deploy/make-base.sh and kept between runs), DSAS_E2E_KEEP=1 keeps the output
# directory,
# DSAS_E2E_FAIL_AFTER=N fails on purpose after the N-th passed check (to test the teardown).
# Skips (exit 0, "SKIP: ...") only when there is no Docker engine; fails on anything else.
set -euo pipefail

ROOT=$(cd "$(dirname "$0")/../.." && pwd)
cd "$ROOT"
TAG=e2e
FAIL_AFTER=${DSAS_E2E_FAIL_AFTER:-}
# shellcheck source=tests/containers/lib.sh
. "$ROOT/tests/containers/lib.sh"
# The whole run under one bound (600 s by default); skips without a Docker engine.
ct_bounded "${DSAS_E2E_TIMEOUT:-600}" "$0" "$@"

ct_require docker-compose curl python3

BIN_DIR=${DSAS_E2E_BIN_DIR:-target/debug}
ct_project "$BIN_DIR" "${DSAS_E2E_BASE_IMAGE:-dsas-base:bookworm}" \
  "$ROOT/deploy/compose.yaml" "$ROOT/tests/containers/compose.e2e.yaml"
REALTIME=${DSAS_E2E_REALTIME:-8}
SIMS=(sim1 sim2 sim3 sim4 sim5 sim6 sim7 sim8)
# The two designs (tests/containers/compose.e2e.yaml: A for sim1-sim4, B for sim5-sim8). Each simulator's
# three scenarios need one Theorem 1 problem: the lane change's differs only in T_d,max of (11), which the
# server derives from the same synthesis (control::retarget).
DESIGNS=(a b)
declare -A TAU1=([a]=0.5 [b]=0.8)
EXPECTED_SYNTHESES=${#DESIGNS[@]}

export DSAS_OUT=$OUT
# A connect timeout above the client's 2 s default: on a machine loaded by compilations (load 12 on 2
# cores seen here) a connection at a scenario's start took longer, and the client does not retry that one.
# Reconnection backoff capped at 0.5 s (default 2 s), so that the simulators are back on the new server
# soon after it listens. Every 100th step in trace.csv: at every step the eight simulators would write
# 680 MB of CSV; the summaries (what is checked) are computed over every step either way.
CONNECT="--connect-timeout-ms 10000"
export DSAS_RUN_ARGS="--realtime $REALTIME --no-plots --trace-every 100 --max-backoff-ms 500 $CONNECT"

# On any failure, the server's last words; then the teardown (ct_traps).
on_failure() {
  [ -n "${SERVER:-}" ] || return 0
  log "failed (exit $1); server log tail:"
  timeout 30 docker logs --tail 30 "$SERVER" 2>&1 | sed 's/^/    /'
}
ct_traps "${DSAS_E2E_KEEP:-}"

# The simulators run as uid 10001 and write their summaries here.
if [ "$(id -u)" = 0 ]; then chown 10001:10001 "$OUT"; else chmod 0777 "$OUT"; fi
compose config -q || fail "deploy/compose.yaml with tests/containers/compose.e2e.yaml does not validate"

# --- the two gain sets on the host, while the images build ---------------------------------------------
# The simulators name their problem by these files (compose.e2e.yaml); the server's syntheses must give
# the same gain sets.
for d in "${DESIGNS[@]}"; do ct_host_synth_start "$d" "{\"design\": {\"tau1Candidates\": [${TAU1[$d]}]}}"; done

# --- images -------------------------------------------------------------------------------------------
# The client first, then the proxy, then the server: each builds the stages before it (legacy builder).
ct_build "$BIN_DIR" client="$CLIENT_IMAGE" proxy="$PROXY_IMAGE" server="$SERVER_IMAGE"
pass "images built ($(ct_size "$SERVER_IMAGE") server, $(ct_size "$CLIENT_IMAGE") client), both run as 10001:10001"

for d in "${DESIGNS[@]}"; do ct_host_synth_wait "$d"; done
log "host syntheses done"

# --- helpers ------------------------------------------------------------------------------------------
cid() { ct_cid "$1"; }
wait_healthy() { ct_wait_healthy "$@"; }
METRICS_URL=
GRPC_ADDR=
find_ports() {
  METRICS_URL="http://$(ct_port "$1" 9464)/metrics"
  GRPC_ADDR=$(ct_port "$1" 50051)
}
# metric NAME: the sum over its series at the server, or empty when the server cannot be read.
metric() { ct_metric "$METRICS_URL" "$1"; }
# The simulator containers (their ids, once started) and how many still run.
declare -A CID=()
running_sims() { docker inspect -f '{{.State.Status}}' "${CID[@]}" | grep -c '^running' || true; }
sim_exit_codes() {
  local s
  for s in "${SIMS[@]}"; do echo "$s $(docker inspect -f '{{.State.Status}} {{.State.ExitCode}}' "${CID[$s]}")"; done
}
sim_failure() {
  sim_exit_codes >&2
  local s
  for s in "${SIMS[@]}"; do docker logs --tail 5 "${CID[$s]}" 2>&1 | sed "s/^/    $s: /" >&2 || true; done
  fail "$1"
}

# --- server -------------------------------------------------------------------------------------------
log "starting project $PROJECT: the server"
compose up -d --no-build server >/dev/null 2>&1 || fail "docker-compose up server"
SERVER=$(cid server)
[ -n "$SERVER" ] || fail "no server container"
wait_healthy "$SERVER" 60
find_ports "$SERVER"
[ "$(metric dsas_syntheses_total)" = 0 ] || fail "a fresh server reports syntheses"
pass "server healthy (dsas-server healthcheck), gRPC at $GRPC_ADDR, metrics at $METRICS_URL"

# --- the fleet: 8 simulators, two designs ---------------------------------------------------------------
NSIM=${#SIMS[@]}
log "starting $NSIM simulators (designs ${DESIGNS[*]}, realtime x$REALTIME)"
compose up -d --no-build --no-deps "${SIMS[@]}" >/dev/null 2>&1 || fail "docker-compose up simulators"
for s in "${SIMS[@]}"; do
  CID[$s]=$(cid "$s")
  [ -n "${CID[$s]}" ] || fail "no container for $s"
done
# Wait for the syntheses, then for every simulator to be streaming.
t=$(date +%s)
deadline=$(( t + 240 ))
# (curl every 0.25 s, the docker CLI only every 2 s: the syntheses and simulators need the CPU.)
n=0
while :; do
  active=$(metric dsas_active_streams)
  [ "${active:-0}" -ge "$NSIM" ] && break
  [ $(( n++ % 8 )) != 7 ] || [ "$(running_sims)" = "$NSIM" ] || sim_failure "a simulator ended before streaming"
  [ "$(date +%s)" -lt "$deadline" ] || fail "only ${active:-?} of $NSIM Step streams after 240 s"
  sleep 0.25
done
syn=$(metric dsas_syntheses_total)
[ "$syn" = "$EXPECTED_SYNTHESES" ] || fail "dsas_syntheses_total = $syn, expected $EXPECTED_SYNTHESES"
[ "$(metric dsas_synthesis_failures_total)" = 0 ] || fail "synthesis failures"
pass "$NSIM Step streams open $(( $(date +%s) - t )) s after the start; exactly $syn syntheses for $EXPECTED_SYNTHESES distinct gain sets"

# --- kill the server mid-run (in the first scenario), replace it on the same volume ---------------------
log "docker kill the server"
docker kill "$SERVER" >/dev/null
t_kill=$(date +%s.%N)
# A new container, not the killed one restarted: what survives must be on the volume, not in the
# container's own layer (as when a pod is replaced); it comes back under the same name, at a new address.
compose up -d --no-build --no-deps --force-recreate server >/dev/null 2>&1 || fail "docker-compose up server (again)"
OLD=$SERVER
SERVER=$(cid server)
[ -n "$SERVER" ] && [ "$SERVER" != "$OLD" ] || fail "no new server container"
[ "$(running_sims)" = "$NSIM" ] || sim_failure "a simulator died with the server"
pass "all $NSIM simulators still running $(awk -v a="$t_kill" -v b="$(date +%s.%N)" 'BEGIN{printf "%.1f", b-a}') s after the kill, on driver-only torque"
mounts=$(docker inspect -f '{{range .Mounts}}{{.Name}}:{{.Destination}} {{end}}' "$SERVER")
case " $mounts" in
  *" ${PROJECT}_store:/var/lib/dsas "*) ;;
  *) fail "the new server does not mount the project's store volume ($mounts)" ;;
esac
find_ports "$SERVER"
# Every simulator reconnects (its Step stream re-opened with the gain-set id the new server resolves
# from its store).
deadline=$(( $(date +%s) + 60 ))
n=0
while :; do
  active=$(metric dsas_active_streams)
  [ "${active:-0}" -ge "$NSIM" ] && break
  [ $(( n++ % 8 )) != 7 ] || [ "$(running_sims)" = "$NSIM" ] || sim_failure "a simulator ended during the outage"
  [ "$(date +%s)" -lt "$deadline" ] || fail "only ${active:-?} of $NSIM Step streams re-opened 60 s after the restart"
  sleep 0.25
done
outage=$(awk -v a="$t_kill" -v b="$(date +%s.%N)" 'BEGIN{printf "%.1f", b-a}')
[ "$(metric dsas_syntheses_total)" = 0 ] || fail "the new server synthesised"
pass "new server container on the same store volume; all $NSIM simulators back on it $outage s after the kill, 0 syntheses"
wait_healthy "$SERVER" 60

# A client that asks after the restart (from the host, through the published port) is answered from the
# store, with the gain set the host computed itself.
hits0=$(metric dsas_gain_cache_hits_total)
"$BIN_DIR/dsas" synth --server "http://$GRPC_ADDR" $CONNECT --problem "$OUT/problem-a.json" \
  --out "$OUT/late-a.json" >"$OUT/late-synth.txt" 2>&1 \
  || { cat "$OUT/late-synth.txt" >&2; fail "dsas synth against the restarted server"; }
hits=$(metric dsas_gain_cache_hits_total)
[ "${hits:-0}" -gt "${hits0:-0}" ] || fail "no cache hit for the late client (dsas_gain_cache_hits_total ${hits0:-?} -> ${hits:-?})"
[ "$(metric dsas_syntheses_total)" = 0 ] || fail "the restarted server synthesised for a stored gain set"
diff=$(python3 - "$OUT/late-a.json" "$OUT/gain-set-a.json" <<'EOF'
import json, sys
a, b = (json.load(open(p)) for p in sys.argv[1:])
if a["id"] != b["id"]:
    sys.exit(f"ids differ: server {a['id']}, host {b['id']}")
d = 0.0
for k in ("gains", "lyapunovP"):
    for x, y in zip(a[k]["data"], b[k]["data"], strict=True):
        d = max(d, abs(x - y) / max(1.0, abs(y)))
if d > 1e-9:
    sys.exit(f"gains differ by {d:.3g} (relative)")
print(f"{d:.1g}")
EOF
) || fail "the server's gain set is not the host's: $diff"
pass "late client answered from the store (cache hits ${hits0:-0} -> $hits, 0 syntheses), the host's gain set (largest difference $diff)"

# --- the end of the run -------------------------------------------------------------------------------
log "waiting for the simulators to finish"
# docker wait rather than polling: the simulators are CPU-bound here, every docker CLI call slows them.
timeout 240 docker wait "${CID[@]}" >/dev/null || sim_failure "simulators still running after 240 s"
sim_exit_codes | grep -qv ' exited 0$' && sim_failure "a simulator exited non-zero"
[ "$(metric dsas_syntheses_total)" = 0 ] || fail "the restarted server synthesised during the run"
[ "$(metric dsas_synthesis_failures_total)" = 0 ] || fail "synthesis failures after the restart"
pass "all simulator containers exited 0; the new server synthesised nothing"

# --- the summaries ------------------------------------------------------------------------------------
python3 - "$OUT" "${SIMS[@]}" <<'EOF' || fail "summary checks"
import json, pathlib, sys

out = pathlib.Path(sys.argv[1])
sims = sys.argv[2:]
url = "http://server:50051"
scenarios = ["wind-gust", "assistance-levels", "lane-change"]
problems = []

def load(p):
    try:
        return json.loads(p.read_text())
    except (OSError, ValueError) as e:
        problems.append(f"{p}: {e}")
        return None

# The gain-set id each simulator must have used: its design's (sim1-4: A, sim5-8: B, compose.e2e.yaml)
# for the first two scenarios; the lane change's is the same design retargeted (another id, one per design).
ids = {d: load(out / f"gain-set-{d}.json")["id"] for d in "ab"}
lane_ids = {"a": set(), "b": set()}
total_outage = 0
for i, sim in enumerate(sims):
    design = "a" if i < len(sims) // 2 else "b"
    runs = {}
    for scn in scenarios:
        s = load(out / sim / scn / "summary.json")
        if s is not None:
            runs[scn] = s
    if len(runs) != len(scenarios):
        problems.append(f"{sim}: summaries of {sorted(runs)}, expected {scenarios}")
        continue
    for scn in ("wind-gust", "assistance-levels"):
        if runs[scn]["gain_set_id"] != ids[design]:
            problems.append(f"{sim}/{scn}: gain set {runs[scn]['gain_set_id'][:16]}, not design {design}'s")
    lane_ids[design].add(runs["lane-change"]["gain_set_id"])
    if runs["assistance-levels"]["constraints_respected"] is not True:
        problems.append(f"{sim}/assistance-levels: state constraints (24) violated")
    outage = sum(s["controller_outage_steps"] for s in runs.values())
    reconnects = sum(s["controller_reconnects"] for s in runs.values())
    if outage <= 0:
        problems.append(f"{sim}: no controller outage reported although the server was killed")
    if reconnects < 1:
        problems.append(f"{sim}: no reconnection reported")
    for scn, s in runs.items():
        if s["controller"] != url:
            problems.append(f"{sim}/{scn}: controller {s['controller']!r}, not {url}")
        if s["controller_outage_steps"] > 0 and not s["first_controller_outage"]:
            problems.append(f"{sim}/{scn}: outage without first_controller_outage")
        if s["controller_outage_steps"] >= s["steps"]:
            problems.append(f"{sim}/{scn}: the controller never answered ({s['controller_outage_steps']} outage steps)")
    total_outage += outage
    where = ", ".join(f"{k} {v['controller_outage_s']:.1f} s" for k, v in runs.items() if v["controller_outage_steps"] > 0)
    print(f"  {sim} (design {design}): driver-only torque in {where}; {reconnects} reconnection(s)")
for d, s in lane_ids.items():
    if len(s) != 1 or ids[d] in s:
        problems.append(f"design {d}: lane-change gain sets {sorted(x[:16] for x in s)}, expected one retargeted id")

if problems:
    print("\n".join("  " + p for p in problems), file=sys.stderr)
    sys.exit(1)
print(f"  every summary present; {total_outage} outage steps in all")
EOF
pass "every simulator: three scenarios summarised with its design's gain set, outage reported, reconnected, assistance-levels within (24)"

log "container-test: $PASSED passed, 0 failed ($(( $(date +%s) - T0 )) s before the teardown)"
