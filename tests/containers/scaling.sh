#!/usr/bin/env bash
# Benchmark of issue 12 (not a step of `make test`): how many simulators at 1 kHz one replica core
# carries, and how that changes with 1, 2 and 3 replicas behind the HAProxy proxy, on this machine.
#
# A simulator here is one client of `dsas fleet` (its own connection and Step stream, the wind-gust
# scenario at dt = 1 ms paced at real time, `--realtime 1`): it sends a sample, waits for the answer,
# integrates, and sleeps to the next millisecond. A fleet of N simulators is "carried" when all N finish
# with no failed client and no controller outage and the step phase took at most 5 % longer than the
# simulated time (a simulator whose round trips do not fit its 1 ms falls behind the clock); the stricter
# figure also asks that the round trip's p99 be within the 1 ms step. For each configuration the fleet
# grows through the sizes until one is not carried; every run is printed (steps/s in all, round-trip
# p50/p99, the step phase against real time, the load average before it).
#
# Configurations, in this order (the designs move with the replicas, and the new replicas fill them from
# their peers: 0 syntheses after the first):
#   direct-1cpu   the fleet straight to replica1 (no proxy), replica1 limited to one CPU (docker --cpus 1)
#   proxy-1       through the proxy, replica1 only (one CPU lifted: --cpus 0)
#   proxy-2       replica1 and replica2
#   proxy-3       all three
# The fleet, the proxy and the replicas share the machine's cores: the printed load average says how much
# else ran. The fleet runs VEHICLES distinct designs (client i: the Table 1 car + 100 kg * (i mod
# VEHICLES)), so their routing keys spread over the replicas.
#
#   tests/containers/scaling.sh        # uses the binaries in target/debug (cargo build --workspace)
#
# Environment: DSAS_SCALING_BIN_DIR (default target/debug; its dev profile is optimised), DSAS_SCALING_SIZES
# (default "4 8 12 16 24 32 48"), DSAS_SCALING_SECS (simulated seconds per run, default 10),
# DSAS_SCALING_VEHICLES (default 6), DSAS_SCALING_TIMEOUT (the whole run, s, default 1500),
# DSAS_SCALING_BASE_IMAGE (default dsas-base:bookworm), DSAS_SCALING_KEEP=1 keeps the output directory
# (OUT/results.json: every run). Skips (exit 0) only without a Docker engine.
set -euo pipefail

ROOT=$(cd "$(dirname "$0")/../.." && pwd)
cd "$ROOT"
TAG=scaling
# shellcheck source=tests/containers/lib.sh
. "$ROOT/tests/containers/lib.sh"
ct_bounded "${DSAS_SCALING_TIMEOUT:-1500}" "$0" "$@"

ct_require docker-compose curl python3
BIN_DIR=${DSAS_SCALING_BIN_DIR:-target/debug}
ct_project "$BIN_DIR" "${DSAS_SCALING_BASE_IMAGE:-dsas-base:bookworm}" \
  "$ROOT/deploy/compose.yaml" "$ROOT/deploy/compose.replicas.yaml"
for i in 1 2 3; do
  export "DSAS_REPLICA${i}_GRPC_PUBLISH=127.0.0.1:" "DSAS_REPLICA${i}_METRICS_PUBLISH=127.0.0.1:"
done
NETWORK="${PROJECT}_default"
read -r -a SIZES <<<"${DSAS_SCALING_SIZES:-4 8 12 16 24 32 48}"
SECS=${DSAS_SCALING_SECS:-10}
VEHICLES=${DSAS_SCALING_VEHICLES:-6}
declare -A CID=() METRICS=()
PROXY=
ct_traps "${DSAS_SCALING_KEEP:-}"
if [ "$(id -u)" = 0 ]; then chown 10001:10001 "$OUT"; else chmod 0777 "$OUT"; fi

ct_build "$BIN_DIR" client="$CLIENT_IMAGE" proxy="$PROXY_IMAGE" server="$SERVER_IMAGE"
pass "images built"

# replica_up NAME: started, healthy, and (once the proxy runs) UP in its view.
replica_up() {
  compose up -d --no-build --no-deps "$1" >/dev/null 2>&1 || fail "docker-compose up $1"
  ct_find_replica "$1"
  ct_wait_healthy "${CID[$1]}" 60
  [ -z "$PROXY" ] || ct_wait_proxy_state "$1" "^UP L7OK$" 30 >/dev/null
}
# fleet CONFIG URL N: one paced fleet of N simulators against URL; appends its report to OUT/runs.jsonl
# with the configuration; returns 0 when it was carried with the round trip's p99 within 1 ms, 4 when
# carried beyond that p99, 3 when not carried.
fleet() {
  local config=$1 url=$2 n=$3 load
  load=$(cut -d' ' -f1 /proc/loadavg)
  timeout $((SECS * 4 + 120)) docker run --rm --label "com.docker.compose.project=$PROJECT" --network "$NETWORK" \
    "$CLIENT_IMAGE" fleet --server "$url" --clients "$n" --vehicles "$VEHICLES" --scenario wind-gust \
    --dt 0.001 --duration "$SECS" --realtime 1 --connect-timeout-ms 10000 --json --quiet \
    >"$OUT/fleet.json" 2>"$OUT/fleet.err" || { tail -5 "$OUT/fleet.err" >&2; fail "$config: dsas fleet --clients $n"; }
  python3 - "$config" "$n" "$SECS" "$load" "$OUT/fleet.json" "$OUT/runs.jsonl" <<'EOF'
import json, sys
config, n, secs, load, path, runs = sys.argv[1], int(sys.argv[2]), float(sys.argv[3]), sys.argv[4], sys.argv[5], sys.argv[6]
r = json.load(open(path))
lat = r["step_latency"]
pace = r["step_phase_seconds"] / secs
carried = r["failed_clients"] == 0 and r["outage_steps"] == 0 and pace <= 1.05
row = dict(config=config, simulators=n, carried=carried, pace=round(pace, 3),
           steps_per_second=round(r["steps_per_second"]), p50_us=round(lat["p50_us"]), p99_us=round(lat["p99_us"]),
           outage_steps=r["outage_steps"], failed=r["failed_clients"], load_before=float(load))
open(runs, "a").write(json.dumps(row) + "\n")
print(f"  {config:12} {n:3} simulators: {'carried' if carried else 'NOT carried'}; step phase {pace:.3f} x real time, "
      f"{r['steps_per_second']:.0f} steps/s, round trip p50 {lat['p50_us']:.0f} us p99 {lat['p99_us']:.0f} us, "
      f"{r['outage_steps']} outage steps, {r['failed_clients']} failed (load {load})")
sys.exit(3 if not carried else (0 if lat["p99_us"] <= 1000 else 4))
EOF
}
# sweep CONFIG URL: fleets of growing size until one is not carried; CARRIED[CONFIG] = the largest carried,
# STRICT[CONFIG] the largest carried with p99 within 1 ms.
declare -A CARRIED=() STRICT=()
sweep() {
  local n rc
  CARRIED[$1]=0
  STRICT[$1]=0
  for n in "${SIZES[@]}"; do
    set +e
    fleet "$1" "$2" "$n"
    rc=$?
    set -e
    case $rc in
      0) CARRIED[$1]=$n STRICT[$1]=$n ;;
      4) CARRIED[$1]=$n ;;
      3) break ;;
      *) exit "$rc" ;;
    esac
  done
  log "$1: largest fleet carried at 1 kHz: ${CARRIED[$1]} of (${SIZES[*]}); with p99 within 1 ms: ${STRICT[$1]}"
}

# --- replica1 alone, one CPU, straight -------------------------------------------------------------------
replica_up replica1
docker update --cpus 1 "${CID[replica1]}" >/dev/null
# A first short fleet synthesises the designs (the one synthesis of each).
timeout 900 docker run --rm --label "com.docker.compose.project=$PROJECT" --network "$NETWORK" "$CLIENT_IMAGE" \
  fleet --server http://replica1:50051 --clients "$VEHICLES" --vehicles "$VEHICLES" --scenario wind-gust \
  --dt 0.001 --duration 0.1 --quiet >/dev/null 2>"$OUT/warm.err" || { cat "$OUT/warm.err" >&2; fail "warm-up fleet"; }
syn=$(ct_total dsas_syntheses_total replica1)
pass "replica1 up (--cpus 1), $VEHICLES designs synthesised ($syn syntheses)"
sweep direct-1cpu http://replica1:50051

# --- through the proxy: 1, 2, 3 replicas -----------------------------------------------------------------
docker update --cpus 0 "${CID[replica1]}" >/dev/null
compose up -d --no-build --no-deps server >/dev/null 2>&1 || fail "docker-compose up server (the proxy)"
PROXY=$(ct_cid server)
PROXY_MONITOR=$(ct_port "$PROXY" 9464)
ct_wait_proxy_state replica1 "^UP L7OK$" 30 >/dev/null
sweep proxy-1 http://server:50051
replica_up replica2
sweep proxy-2 http://server:50051
replica_up replica3
sweep proxy-3 http://server:50051
syn_end=$(ct_total dsas_syntheses_total replica1 replica2 replica3)
fills=$(ct_total dsas_peer_fills_total replica1 replica2 replica3)
[ "$syn_end" = "$syn" ] || fail "$((syn_end - syn)) syntheses after the first $syn (the designs should move by peer fill)"
pass "the designs moved by peer fill ($fills fills, 0 syntheses after the first $syn)"
for r in replica1 replica2 replica3; do
  log "  $r: $(ct_total dsas_step_streams_total "$r") Step streams served"
done
log "largest fleet carried at 1 kHz: direct to one replica on one CPU ${CARRIED[direct-1cpu]} (p99 within 1 ms: ${STRICT[direct-1cpu]}); through the proxy with 1, 2, 3 replicas ${CARRIED[proxy-1]}, ${CARRIED[proxy-2]}, ${CARRIED[proxy-3]} (p99 within 1 ms: ${STRICT[proxy-1]}, ${STRICT[proxy-2]}, ${STRICT[proxy-3]}; cores: $(nproc))"
cp "$OUT/runs.jsonl" "$OUT/results.json"
log "scaling: $PASSED passed ($(( $(date +%s) - T0 )) s)"
