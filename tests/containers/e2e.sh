#!/usr/bin/env bash
# Containerised end-to-end test (issue 5): one dsas-server container and a fleet of simulator containers
# (deploy/compose.yaml: sim1..sim8 running the paper's three scenarios, and with the profile "mixed" a
# `dsas fleet` container driving two vehicles, so that two distinct gain sets are in play) over a compose
# network. It checks
#   - the server synthesised exactly once per distinct gain set (dsas_syntheses_total == 2, no failure),
#   - after `docker kill` of the server mid-run, the simulators kept driving (driver-only torque) and
#     reported it (controller_outage_steps > 0), reconnected to the server restarted on the same volume
#     (controller_reconnects >= 1), and finished with exit 0 and every scenario's summary,
#   - the restarted server answered from its store: no synthesis (dsas_syntheses_total == 0 after the
#     restart) and a cache hit for a client that asks after the restart.
#
#   tests/containers/e2e.sh            # uses the binaries in target/debug (cargo build --workspace)
#
# Environment: DSAS_E2E_BIN_DIR (default target/debug, inside the repository), DSAS_E2E_TIMEOUT (the
# whole run, s, default 900), DSAS_E2E_REALTIME (pace of the simulators, default 5: the 90 + 55 + 80 s of
# simulated driving take 45 s), DSAS_E2E_KEEP=1 keeps the output directory.
# Skips (exit 0, "SKIP: ...") only when there is no Docker engine; fails on anything else.
set -euo pipefail

ROOT=$(cd "$(dirname "$0")/../.." && pwd)
cd "$ROOT"
LIMIT=${DSAS_E2E_TIMEOUT:-900}

# The whole run under one bound: re-run this script under timeout(1), which signals the whole process
# group; the EXIT trap below then tears the project down (within --kill-after).
if [ -z "${DSAS_E2E_BOUNDED:-}" ]; then
  if ! command -v docker >/dev/null 2>&1; then
    echo "SKIP: no docker command on PATH: the containerised end-to-end test needs a Docker engine"
    exit 0
  fi
  set +e
  info=$(timeout 30 docker info --format '{{.ServerVersion}}' 2>&1)
  rc=$?
  info=$(echo $info)
  set -e
  if [ $rc = 124 ]; then
    echo "FAIL: docker info did not answer in 30 s (engine hung?)" >&2
    exit 1
  elif [ $rc != 0 ]; then
    echo "SKIP: no Docker engine ($info): the containerised end-to-end test did not run"
    exit 0
  fi
  export DSAS_E2E_BOUNDED=1
  exec timeout --kill-after=90 "$LIMIT" "$0" "$@"
fi

T0=$(date +%s)
PASSED=0
log() { printf '[e2e %4ss] %s\n' "$(( $(date +%s) - T0 ))" "$*"; }
pass() { PASSED=$((PASSED + 1)); log "ok: $*"; }
fail() {
  log "FAIL: $*" >&2
  exit 1
}

command -v docker-compose >/dev/null 2>&1 || fail "docker-compose (v1) is not installed"
command -v curl >/dev/null 2>&1 || fail "curl is not installed"
command -v python3 >/dev/null 2>&1 || fail "python3 is not installed"

BIN_DIR=${DSAS_E2E_BIN_DIR:-target/debug}
for b in dsas-server dsas; do
  [ -x "$BIN_DIR/$b" ] || fail "$BIN_DIR/$b is missing: build first (cargo build --workspace --all-targets)"
done
case $BIN_DIR in
  /*|../*) fail "DSAS_E2E_BIN_DIR must be a path inside the repository (the build context)" ;;
esac

PROJECT="dsas-e2e-$$-$(date +%s)"
SERVER_IMAGE="dsas-e2e-server:$PROJECT"
CLIENT_IMAGE="dsas-e2e-client:$PROJECT"
OUT=$(mktemp -d /tmp/dsas-e2e.XXXXXX)
REALTIME=${DSAS_E2E_REALTIME:-5}
SIMS=(sim1 sim2 sim3 sim4 sim5 sim6 sim7 sim8)
FLEET_CLIENTS=2
# 8 paper simulators and the 2 fleet clients all use the default problem except fleet client 1
# (Table 1 + 100 kg); the lane change's gain set differs only in T_d,max of (11), which the server
# derives from the default synthesis: two Theorem 1 problems in all.
EXPECTED_SYNTHESES=2

export COMPOSE_PROJECT_NAME=$PROJECT
export COMPOSE_PROFILES=mixed
export DSAS_SERVER_IMAGE=$SERVER_IMAGE DSAS_CLIENT_IMAGE=$CLIENT_IMAGE
export DSAS_GRPC_PUBLISH=127.0.0.1: DSAS_METRICS_PUBLISH=127.0.0.1:
export DSAS_OUT=$OUT
export DSAS_RUN_ARGS="--realtime $REALTIME --no-plots" DSAS_FLEET_ARGS="--realtime $REALTIME"
compose() { timeout 300 docker-compose -f "$ROOT/deploy/compose.yaml" --ansi never "$@"; }

cleanup() {
  local rc=$?
  trap - EXIT INT TERM
  if [ $rc != 0 ]; then
    log "failed (exit $rc); server log tail:"
    timeout 30 docker-compose -f "$ROOT/deploy/compose.yaml" logs --no-color --tail 30 server 2>&1 | sed 's/^/    /' || true
  fi
  log "tearing down $PROJECT"
  timeout 120 docker-compose -f "$ROOT/deploy/compose.yaml" --ansi never down --volumes --remove-orphans --timeout 5 \
    >/dev/null 2>&1 || log "warning: docker-compose down failed"
  # Anything left with the project's label (e.g. after a failed down).
  local left
  left=$(docker ps -aq --filter "label=com.docker.compose.project=$PROJECT" 2>/dev/null || true)
  [ -z "$left" ] || docker rm -f $left >/dev/null 2>&1 || true
  left=$(docker volume ls -q --filter "label=com.docker.compose.project=$PROJECT" 2>/dev/null || true)
  [ -z "$left" ] || docker volume rm -f $left >/dev/null 2>&1 || true
  left=$(docker network ls -q --filter "label=com.docker.compose.project=$PROJECT" 2>/dev/null || true)
  [ -z "$left" ] || docker network rm $left >/dev/null 2>&1 || true
  docker rmi "$SERVER_IMAGE" "$CLIENT_IMAGE" >/dev/null 2>&1 || true
  # The builder stage's untagged image (the binaries and the assembled root filesystems).
  docker image prune -f --filter "label=org.dsas.build=$PROJECT" >/dev/null 2>&1 || true
  if [ -n "${DSAS_E2E_KEEP:-}" ]; then
    log "output kept in $OUT"
  else
    rm -rf "$OUT"
  fi
  exit $rc
}
trap cleanup EXIT
trap 'exit 130' INT
trap 'log "timed out or terminated"; exit 124' TERM

# The simulators run as uid 10001 and write their summaries here.
if [ "$(id -u)" = 0 ]; then chown 10001:10001 "$OUT"; else chmod 0777 "$OUT"; fi

# --- images -------------------------------------------------------------------------------------------
timeout 300 "$ROOT/deploy/make-base.sh" dsas-base:bookworm
for target in server client; do
  image=$SERVER_IMAGE
  [ $target = server ] || image=$CLIENT_IMAGE
  log "building $image (target $target, binaries from $BIN_DIR)"
  timeout 600 docker build -q -f deploy/Dockerfile --target $target -t "$image" \
    --build-arg BASE_IMAGE=dsas-base:bookworm --build-arg PREBUILT="$BIN_DIR" --build-arg BUILD_LABEL="$PROJECT" . >/dev/null 2>"$OUT/build.err" \
    || { cat "$OUT/build.err" >&2; fail "docker build of the $target image"; }
done
user=$(docker image inspect -f '{{.Config.User}}' "$SERVER_IMAGE")
[ "$user" = 10001:10001 ] || fail "server image user is '$user', not the unprivileged 10001:10001"
pass "images built ($(docker image inspect -f '{{.Size}}' "$SERVER_IMAGE" | awk '{printf "%.0f MB", $1/1e6}') server, $(docker image inspect -f '{{.Size}}' "$CLIENT_IMAGE" | awk '{printf "%.0f MB", $1/1e6}') client), non-root"

# --- helpers ------------------------------------------------------------------------------------------
server_cid() { compose ps -q server; }
wait_healthy() {
  local cid=$1 deadline=$(( $(date +%s) + $2 )) st
  while :; do
    st=$(docker inspect -f '{{.State.Status}} {{.State.Health.Status}}' "$cid")
    case $st in
      "running healthy") return 0 ;;
      running*) ;;
      *) fail "server container is '$st'" ;;
    esac
    [ "$(date +%s)" -lt "$deadline" ] || fail "server not healthy after $2 s ($st)"
    sleep 1
  done
}
METRICS_URL=
find_metrics() {
  local hp
  hp=$(docker port "$1" 9464/tcp | grep -m1 '^127\.0\.0\.1:') || fail "metrics port not published on loopback"
  METRICS_URL="http://$hp/metrics"
}
# metric NAME: the sum over its series (counters and gauges), or empty when the server cannot be read.
metric() {
  curl -fsS --max-time 5 "$METRICS_URL" 2>/dev/null |
    awk -v n="$1" '$1 == n || index($1, n "{") == 1 { s += $2; f = 1 } END { if (f) printf "%.0f\n", s }'
}
# The simulator containers (their ids, once started) and how many still run.
declare -A CID=()
sim_states() { docker inspect -f '{{.State.Status}} {{.State.ExitCode}}' "${CID[@]}"; }
running_sims() { sim_states | grep -c '^running' || true; }
sim_exit_codes() {
  local s
  for s in "${!CID[@]}"; do echo "$s $(docker inspect -f '{{.State.Status}} {{.State.ExitCode}}' "${CID[$s]}")"; done
}

# --- server -------------------------------------------------------------------------------------------
compose config -q || fail "deploy/compose.yaml does not validate"
log "starting project $PROJECT: the server"
compose up -d --no-build server >/dev/null 2>&1 || fail "docker-compose up server"
SERVER=$(server_cid)
wait_healthy "$SERVER" 60
find_metrics "$SERVER"
[ "$(metric dsas_syntheses_total)" = 0 ] || fail "a fresh server reports syntheses"
pass "server healthy (dsas-server healthcheck), metrics at $METRICS_URL"

# --- the fleet: 8 paper simulators and a 2-vehicle fleet ------------------------------------------------
STREAMS=$(( ${#SIMS[@]} + FLEET_CLIENTS ))
log "starting ${#SIMS[@]} simulators and a $FLEET_CLIENTS-client fleet (realtime x$REALTIME)"
compose up -d --no-build --no-deps "${SIMS[@]}" fleet >/dev/null 2>&1 || fail "docker-compose up simulators"
for s in "${SIMS[@]}" fleet; do
  CID[$s]=$(compose ps -q "$s")
  [ -n "${CID[$s]}" ] || fail "no container for $s"
done
NSIM=${#CID[@]}
# Wait for the syntheses, then for every simulator to be streaming.
deadline=$(( $(date +%s) + 480 ))
while :; do
  active=$(metric dsas_active_streams)
  [ "${active:-0}" -ge "$STREAMS" ] && break
  [ "$(running_sims)" = "$NSIM" ] || { sim_exit_codes >&2; fail "a simulator ended before streaming"; }
  [ "$(date +%s)" -lt "$deadline" ] || fail "only ${active:-?} of $STREAMS Step streams after 480 s"
  sleep 1
done
syn=$(metric dsas_syntheses_total)
[ "$syn" = $EXPECTED_SYNTHESES ] || fail "dsas_syntheses_total = $syn, expected $EXPECTED_SYNTHESES"
[ "$(metric dsas_synthesis_failures_total)" = 0 ] || fail "synthesis failures"
pass "$STREAMS Step streams open; exactly $syn syntheses for $EXPECTED_SYNTHESES distinct gain sets"

# --- kill the server mid-run, restart it on the same volume -------------------------------------------
sleep 2
log "docker kill the server"
docker kill "$SERVER" >/dev/null
sleep 3
[ "$(running_sims)" = "$NSIM" ] || { sim_exit_codes >&2; fail "a simulator died with the server"; }
pass "all simulators still running 3 s after the server was killed"
log "restarting the server container (same store volume)"
docker start "$SERVER" >/dev/null
wait_healthy "$SERVER" 60
find_metrics "$SERVER"
[ "$(metric dsas_syntheses_total)" = 0 ] || fail "the restarted server synthesised"
pass "server restarted and healthy"

# A client that asks after the restart is answered from the store.
log "a new client asks for the default gain set"
compose run --rm --no-deps -T sim1 synth --server http://server:50051 >"$OUT/late-synth.txt" 2>&1 \
  || { cat "$OUT/late-synth.txt" >&2; fail "dsas synth against the restarted server"; }
hits=$(metric dsas_gain_cache_hits_total)
[ "${hits:-0}" -ge 1 ] || fail "no cache hit on the restarted server (dsas_gain_cache_hits_total = ${hits:-?})"
[ "$(metric dsas_syntheses_total)" = 0 ] || fail "the restarted server synthesised for a stored gain set"
pass "restarted server answered from its store ($hits cache hits, 0 syntheses)"

# --- the end of the run -------------------------------------------------------------------------------
log "waiting for the simulators to finish"
deadline=$(( $(date +%s) + 480 ))
while [ "$(running_sims)" != 0 ]; do
  [ "$(date +%s)" -lt "$deadline" ] || { sim_exit_codes >&2; fail "simulators still running after 480 s"; }
  sleep 2
done
codes=$(sim_exit_codes)
if echo "$codes" | grep -qv ' exited 0$'; then
  echo "$codes" >&2
  for s in "${!CID[@]}"; do docker logs --tail 5 "${CID[$s]}" >&2 || true; done
  fail "a simulator exited non-zero"
fi
pass "all simulator containers exited 0"
[ "$(metric dsas_syntheses_total)" = 0 ] || fail "the restarted server synthesised during the run"
[ "$(metric dsas_synthesis_failures_total)" = 0 ] || fail "synthesis failures after the restart"
docker logs "${CID[fleet]}" >"$OUT/fleet.json" 2>"$OUT/fleet.err" || true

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

def check_run(name, runs):
    """runs: scenario -> summary of one simulator."""
    outage = sum(s["controller_outage_steps"] for s in runs.values())
    reconnects = sum(s["controller_reconnects"] for s in runs.values())
    if outage <= 0:
        problems.append(f"{name}: no controller outage reported although the server was killed")
    if reconnects < 1:
        problems.append(f"{name}: no reconnection reported")
    for scn, s in runs.items():
        if s["controller"] != url:
            problems.append(f"{name}/{scn}: controller {s['controller']!r}, not {url}")
        if s["controller_outage_steps"] > 0 and not s["first_controller_outage"]:
            problems.append(f"{name}/{scn}: outage without first_controller_outage")
        if s["controller_outage_steps"] >= s["steps"]:
            problems.append(f"{name}/{scn}: the controller never answered ({s['controller_outage_steps']} outage steps)")
    return outage, reconnects

total_outage = 0
for sim in sims:
    runs = {}
    for scn in scenarios:
        s = load(out / sim / scn / "summary.json")
        if s is not None:
            runs[scn] = s
    if len(runs) != len(scenarios):
        problems.append(f"{sim}: summaries of {sorted(runs)}, expected {scenarios}")
        continue
    if runs["assistance-levels"]["constraints_respected"] is not True:
        problems.append(f"{sim}/assistance-levels: state constraints (24) violated")
    o, r = check_run(sim, runs)
    total_outage += o
    print(f"  {sim}: outage steps {o}, reconnects {r}, first outage in "
          + ", ".join(k for k, v in runs.items() if v["controller_outage_steps"] > 0))

# The fleet: client-000 (default car) and client-001 (+100 kg), one wind gust each; its report on stdout.
report = load(out / "fleet.json")
if report is not None:
    if report["distinct_gain_sets"] != 2 or report["failed_clients"] != 0:
        problems.append(f"fleet report: {report['distinct_gain_sets']} gain sets (expected 2), "
                        f"errors {report['errors']}")
    masses = sorted(c["vehicle_mass_kg"] for c in report["per_client"])
    if len(masses) != 2 or masses[0] == masses[1]:
        problems.append(f"fleet report: vehicle masses {masses}, expected two different ones")
fleet = sorted((out / "fleet").glob("client-*/wind-gust/summary.json"))
if len(fleet) != 2:
    problems.append(f"fleet: {len(fleet)} client summaries, expected 2")
for p in fleet:
    s = load(p)
    if s is not None:
        o, r = check_run(f"fleet/{p.parent.parent.name}", {"wind-gust": s})
        total_outage += o

if problems:
    print("\n".join("  " + p for p in problems), file=sys.stderr)
    sys.exit(1)
print(f"  every summary present; {total_outage} outage steps in all")
EOF
pass "every simulator: all three scenarios summarised, outage reported, reconnected, assistance-levels within (24)"

log "container-test: $PASSED passed, 0 failed ($(( $(date +%s) - T0 )) s)"
