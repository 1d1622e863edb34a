#!/usr/bin/env bash
# Containerised test of issue 12 phase 2: three dsas-server replicas behind the HAProxy proxy, peers of
# each other (deploy/compose.replicas.yaml: DSAS_PEERS, one peer copy of each synthesis), and sixteen
# simulator containers over four designs, every call carrying its routing key. It checks
#   - exactly four syntheses over all replicas (the sum of dsas_syntheses_total), and every Step stream
#     of a design on one replica (the replicas' own "step stream resolved" log lines), the replica that
#     synthesised it;
#   - `docker kill` mid-run of the replica holding the most designs: its simulators fall back to
#     driver-only torque (counted in their summaries), reconnect through the proxy to the key's new
#     owner, which serves the gain set from its peer copy or fills it from a peer (0 new syntheses), and
#     every stream of a design is again on one replica; the others' simulators are not moved;
#   - a late client (`dsas synth --server` through the proxy) is answered from the store (cached);
#   - every simulator exits 0 with its summary: its design's gain set, the victim's simulators with an
#     outage and a reconnection; the failover time per simulator (kill to first torque again).
#
#   tests/containers/failover.sh       # uses the binaries in target/debug (cargo build --workspace)
#
# Environment: DSAS_FAILOVER_BIN_DIR (default target/debug), DSAS_FAILOVER_TIMEOUT (the whole run, s,
# default 480), DSAS_FAILOVER_BASE_IMAGE (default dsas-base:bookworm), DSAS_FAILOVER_REALTIME (the
# simulators' pace, default 2: 90 s of wind-gust in 45 s), DSAS_FAILOVER_KEEP=1 keeps the output
# directory, DSAS_FAILOVER_FAIL_AFTER=N fails on purpose after the N-th passed check (to test the
# teardown). Skips (exit 0, "SKIP: ...") only when there is no Docker engine; fails on anything else.
set -euo pipefail

ROOT=$(cd "$(dirname "$0")/../.." && pwd)
cd "$ROOT"
TAG=failover
FAIL_AFTER=${DSAS_FAILOVER_FAIL_AFTER:-}
# shellcheck source=tests/containers/lib.sh
. "$ROOT/tests/containers/lib.sh"
ct_bounded "${DSAS_FAILOVER_TIMEOUT:-480}" "$0" "$@"

ct_require docker-compose curl python3
BIN_DIR=${DSAS_FAILOVER_BIN_DIR:-target/debug}
ct_project "$BIN_DIR" "${DSAS_FAILOVER_BASE_IMAGE:-dsas-base:bookworm}" \
  "$ROOT/deploy/compose.yaml" "$ROOT/deploy/compose.replicas.yaml"
REPLICAS=(replica1 replica2 replica3)
for i in 1 2 3; do
  export "DSAS_REPLICA${i}_GRPC_PUBLISH=127.0.0.1:" "DSAS_REPLICA${i}_METRICS_PUBLISH=127.0.0.1:"
done
NETWORK="${PROJECT}_default"
REALTIME=${DSAS_FAILOVER_REALTIME:-2}
# Four designs, one tau_1 candidate each (two conic solves), four simulators each.
DESIGNS=(a b c d)
declare -A PROBLEM=(
  [a]='{"design": {"tau1Candidates": [0.3]}}'
  [b]='{"design": {"tau1Candidates": [0.5]}}'
  [c]='{"design": {"tau1Candidates": [0.8]}}'
  [d]='{"vehicle": {"massKg": 1600}, "design": {"tau1Candidates": [0.5]}}'
)
SIMS=()
declare -A DESIGN_OF=()
for i in $(seq 1 16); do
  SIMS+=("sim$i")
  DESIGN_OF[sim$i]=${DESIGNS[$(( (i - 1) / 4 ))]}
done
# The wind gust at 200 Hz (16 simulators at 1 kHz through the proxy would need more than the 13 000
# steps/s it forwards on this machine: deploy/README.md); a reply later than 1 s is an outage; reconnection
# backoff capped at 0.5 s; a connect timeout for a loaded machine.
RUN_ARGS=(run wind-gust --server http://server:50051 --dt 0.005 --realtime "$REALTIME" --no-plots
  --trace-every 1000 --quiet --max-backoff-ms 500 --connect-timeout-ms 10000)

on_failure() {
  local r
  log "failed (exit $1); log tails:"
  [ -z "${PROXY:-}" ] || timeout 30 docker logs --tail 10 "$PROXY" 2>&1 | sed 's/^/    proxy: /'
  for r in "${REPLICAS[@]}"; do
    [ -z "${CID[$r]:-}" ] || timeout 30 docker logs --tail 10 "${CID[$r]}" 2>&1 | sed "s/^/    $r: /"
  done
}
declare -A CID=() METRICS=() SIM=()
PROXY=
ct_traps "${DSAS_FAILOVER_KEEP:-}"

if [ "$(id -u)" = 0 ]; then chown 10001:10001 "$OUT"; else chmod 0777 "$OUT"; fi
compose config -q || fail "deploy/compose.yaml with deploy/compose.replicas.yaml does not validate"

# --- the four gain sets on the host, while the images build (their ids name the designs) ---------------
for d in "${DESIGNS[@]}"; do ct_host_synth_start "$d" "${PROBLEM[$d]}"; done
ct_build "$BIN_DIR" client="$CLIENT_IMAGE" proxy="$PROXY_IMAGE" server="$SERVER_IMAGE"
pass "images built ($(ct_size "$PROXY_IMAGE") proxy, $(ct_size "$SERVER_IMAGE") server, $(ct_size "$CLIENT_IMAGE") client)"
declare -A ID=() DESIGN_OF_ID=()
for d in "${DESIGNS[@]}"; do
  ct_host_synth_wait "$d"
  ID[$d]=$(python3 -c 'import json, sys; print(json.load(open(sys.argv[1]))["id"])' "$OUT/gain-set-$d.json")
  DESIGN_OF_ID[${ID[$d]}]=$d
  chmod a+r "$OUT/gain-set-$d.json"
done
log "host syntheses done: ${ID[a]:0:8} ${ID[b]:0:8} ${ID[c]:0:8} ${ID[d]:0:8}"

# --- helpers ------------------------------------------------------------------------------------------
# placement SINCE REPLICA...: "ID REPLICA COUNT" for every Step stream resolved on the replicas named
# since the time SINCE (docker logs --since), one line per design and replica.
placement() {
  local since=$1 r
  shift
  for r in "$@"; do
    timeout 30 docker logs --since "$since" "${CID[$r]}" 2>&1 |
      sed -n 's/.*step stream resolved gain_set_id=\([0-9a-f]\{64\}\).*/\1/p' | sort | uniq -c |
      awk -v r="$r" '{ print $2, r, $1 }'
  done
}
# one_replica_per_design PLACEMENT: fails unless every design's streams are on one replica; prints
# "design=replica" pairs.
one_replica_per_design() {
  python3 - "$1" "${ID[a]}" "${ID[b]}" "${ID[c]}" "${ID[d]}" <<'EOF'
import collections, sys
ids = dict(zip(sys.argv[2:], "abcd"))
where = collections.defaultdict(dict)
for line in sys.argv[1].splitlines():
    i, r, n = line.split()
    if i not in ids:
        sys.exit(f"a stream of an unknown gain set {i[:12]} on {r}")
    where[ids[i]][r] = int(n)
bad = {d: w for d, w in where.items() if len(w) != 1}
if bad:
    sys.exit(f"streams of one design on several replicas: {bad}")
print(" ".join(f"{d}={next(iter(w))}" for d, w in sorted(where.items())))
EOF
}
running_sims() { docker inspect -f '{{.State.Status}}' "${SIM[@]}" | grep -c '^running' || true; }
sim_failure() {
  local s
  for s in "${SIMS[@]}"; do
    echo "$s $(docker inspect -f '{{.State.Status}} {{.State.ExitCode}}' "${SIM[$s]}")" >&2
    docker logs --tail 3 "${SIM[$s]}" 2>&1 | sed "s/^/    $s: /" >&2 || true
  done
  fail "$1"
}
# wait_streams N SECONDS REPLICA...: until the replicas named hold N Step streams in all.
wait_streams() {
  local n=$1 deadline=$(( $(date +%s) + $2 )) k=0 active
  shift 2
  while :; do
    active=$(ct_total dsas_active_streams "$@")
    [ "$active" -lt "$n" ] || return 0
    [ $(( k++ % 8 )) != 7 ] || [ "$(running_sims)" = "${#SIMS[@]}" ] || sim_failure "a simulator ended early"
    [ "$(date +%s)" -lt "$deadline" ] || fail "$active of $n Step streams on $* after $2 s"
    sleep 0.25
  done
}

# --- replicas, then the proxy -------------------------------------------------------------------------
ct_replicas_up
pass "${REPLICAS[*]} UP behind the proxy at $PROXY_GRPC, each with DSAS_PEERS (the other two)"

# --- sixteen simulators, four designs -----------------------------------------------------------------
t_start=$(date -u +%Y-%m-%dT%H:%M:%S.%NZ)
for s in "${SIMS[@]}"; do
  SIM[$s]=$(docker run -d --label "com.docker.compose.project=$PROJECT" --network "$NETWORK" -v "$OUT:/out" \
    "$CLIENT_IMAGE" "${RUN_ARGS[@]}" --gain-set "/out/gain-set-${DESIGN_OF[$s]}.json" --out "/out/$s")
done
log "started ${#SIMS[@]} simulators (4 per design), wind-gust at ${REALTIME}x real time"
t=$(date +%s)
wait_streams 16 240 "${REPLICAS[@]}"
syn=$(ct_total dsas_syntheses_total "${REPLICAS[@]}")
[ "$syn" = 4 ] || fail "dsas_syntheses_total over the replicas = $syn, expected 4"
[ "$(ct_total dsas_synthesis_failures_total "${REPLICAS[@]}")" = 0 ] || fail "synthesis failures"
before=$(placement "$t_start" "${REPLICAS[@]}")
owners=$(one_replica_per_design "$before") || fail "placement before the kill: $owners"
declare -A SYN_OF=() OWNER=()
for r in "${REPLICAS[@]}"; do SYN_OF[$r]=$(ct_total dsas_syntheses_total "$r"); done
for p in $owners; do OWNER[${p%=*}]=${p#*=}; done
for r in "${REPLICAS[@]}"; do
  n=0
  for d in "${DESIGNS[@]}"; do [ "${OWNER[$d]}" != "$r" ] || n=$((n + 1)); done
  [ "${SYN_OF[$r]}" = $n ] || fail "$r synthesised ${SYN_OF[$r]} but serves the streams of $n designs ($owners)"
done
pass "16 Step streams $(( $(date +%s) - t )) s after the start; exactly 4 syntheses; each design's streams on the one replica that synthesised it: $owners"

# The copies (one per synthesis, made in the background) before the kill.
deadline=$(( $(date +%s) + 30 ))
until [ "$(ct_total dsas_peer_copies_total "${REPLICAS[@]}")" -ge 4 ]; do
  [ "$(date +%s)" -lt "$deadline" ] || fail "only $(ct_total dsas_peer_copies_total "${REPLICAS[@]}") of 4 peer copies after 30 s"
  sleep 0.25
done
fills0=$(ct_total dsas_peer_fills_total "${REPLICAS[@]}")
pass "each synthesis copied to one peer (dsas_peer_copies_total 4; peer fills $fills0)"

# --- kill the replica with the most designs ------------------------------------------------------------
VICTIM=
for r in "${REPLICAS[@]}"; do
  [ -n "$VICTIM" ] && [ "${SYN_OF[$r]}" -le "${SYN_OF[$VICTIM]}" ] || VICTIM=$r
done
survivors=()
for r in "${REPLICAS[@]}"; do [ "$r" = "$VICTIM" ] || survivors+=("$r"); done
moved=()
for d in "${DESIGNS[@]}"; do [ "${OWNER[$d]}" != "$VICTIM" ] || moved+=("$d"); done
fills_before=$(ct_total dsas_peer_fills_total "${survivors[@]}")
syn_before=$(ct_total dsas_syntheses_total "${survivors[@]}")
sleep 2
t_kill=$(date -u +%Y-%m-%dT%H:%M:%S.%NZ)
docker kill "${CID[$VICTIM]}" >/dev/null
k0=$(date +%s.%N)
log "docker kill $VICTIM (designs ${moved[*]})"
wait_streams 16 90 "${survivors[@]}"
back=$(awk -v a="$k0" -v b="$(date +%s.%N)" 'BEGIN { printf "%.1f", b - a }')
[ "$(running_sims)" = "${#SIMS[@]}" ] || sim_failure "a simulator died with $VICTIM"
[ "$(ct_total dsas_syntheses_total "${survivors[@]}")" = "$syn_before" ] || fail "a synthesis after the kill"
after=$(placement "$t_kill" "${survivors[@]}")
now=$(one_replica_per_design "$after") || fail "placement after the kill: $now"
for p in $now; do
  d=${p%=*} r=${p#*=}
  case " ${moved[*]} " in
    *" $d "*) ;;
    *) fail "design $d (on ${OWNER[$d]}, alive) had streams re-opened after the kill, on $r" ;;
  esac
  OWNER[$d]=$r
done
for d in "${moved[@]}"; do
  [ "${OWNER[$d]}" != "$VICTIM" ] || fail "design $d: no stream re-opened after the kill ($now)"
done
fills_after=$(ct_total dsas_peer_fills_total "${survivors[@]}")
fills=$(( fills_after - fills_before ))
# What a fill costs against a synthesis: the replicas' own histograms (sum / count, ms).
mean_ms() {
  local sum=0 count=0 r v
  for r in "${survivors[@]}"; do
    v=$(curl -fsS --max-time 5 "${METRICS[$r]}" | awk -v n="$1" '$1 == n "_sum" { s = $2 } $1 == n "_count" { c = $2 } END { print s + 0, c + 0 }')
    sum=$(awk -v a="$sum" -v b="${v% *}" 'BEGIN { print a + b }')
    count=$((count + ${v#* }))
  done
  awk -v s="$sum" -v c="$count" 'BEGIN { if (c > 0) printf "%.1f ms (%d)", 1000 * s / c, c; else print "none" }'
}
log "on the survivors: synthesis $(mean_ms dsas_synthesis_duration_seconds), peer fill $(mean_ms dsas_peer_fill_duration_seconds) (mean, count)"
pass "all 16 streams back on ${survivors[*]} $back s after the kill, 0 new syntheses (designs ${moved[*]} now: $now; $fills peer fills after the kill, the rest served from the peer copy)"

# --- a late client ------------------------------------------------------------------------------------
"$BIN_DIR/dsas" synth --server "http://$PROXY_GRPC" --connect-timeout-ms 10000 --problem "$OUT/problem-${moved[0]}.json" \
  --out "$OUT/late.json" >/dev/null 2>"$OUT/late.err" || { cat "$OUT/late.err" >&2; fail "the late client"; }
grep -q "from the server's store" "$OUT/late.err" || { cat "$OUT/late.err" >&2; fail "the late client was not answered from a store"; }
[ "$(python3 -c 'import json, sys; print(json.load(open(sys.argv[1]))["id"])' "$OUT/late.json")" = "${ID[${moved[0]}]}" ] \
  || fail "the late client got another gain set"
[ "$(ct_total dsas_syntheses_total "${survivors[@]}")" = "$syn_before" ] || fail "a synthesis for the late client"
pass "a late client for design ${moved[0]} through the proxy: cached (from the store of its key's owner), the host's id, 0 syntheses"

# --- the end of the run -------------------------------------------------------------------------------
log "waiting for the simulators to finish"
timeout 240 docker wait "${SIM[@]}" >/dev/null || sim_failure "simulators still running after 240 s"
for s in "${SIMS[@]}"; do
  [ "$(docker inspect -f '{{.State.ExitCode}}' "${SIM[$s]}")" = 0 ] || sim_failure "$s exited non-zero"
done
[ "$(ct_total dsas_syntheses_total "${survivors[@]}")" = "$syn_before" ] || fail "a synthesis during the run"
pass "all 16 simulators exited 0; 4 syntheses in all"

victims=()
for s in "${SIMS[@]}"; do
  case " ${moved[*]} " in *" ${DESIGN_OF[$s]} "*) victims+=("$s") ;; esac
done
python3 - "$OUT" "$REALTIME" "${victims[*]}" "${ID[a]}" "${ID[b]}" "${ID[c]}" "${ID[d]}" <<'EOF' || fail "summary checks"
import json, pathlib, statistics, sys
out, realtime, victims = pathlib.Path(sys.argv[1]), float(sys.argv[2]), set(sys.argv[3].split())
ids = dict(zip("abcd", sys.argv[4:]))
problems, failover = [], []
for i in range(1, 17):
    sim, design = f"sim{i}", "abcd"[(i - 1) // 4]
    try:
        s = json.loads((out / sim / "wind-gust" / "summary.json").read_text())
    except (OSError, ValueError) as e:
        problems.append(f"{sim}: {e}")
        continue
    if s["gain_set_id"] != ids[design]:
        problems.append(f"{sim}: gain set {s['gain_set_id'][:12]}, not design {design}'s")
    if s["controller"] != "http://server:50051":
        problems.append(f"{sim}: controller {s['controller']}")
    if s["controller_outage_steps"] >= s["steps"]:
        problems.append(f"{sim}: the controller never answered")
    if sim in victims:
        if s["controller_outage_steps"] <= 0 or s["controller_reconnects"] < 1:
            problems.append(f"{sim}: its replica was killed but it reports {s['controller_outage_steps']} outage steps, "
                            f"{s['controller_reconnects']} reconnections")
        # Driver-only torque from the kill to the first torque again, in wall time (paced simulators).
        failover.append(s["controller_outage_s"] / realtime)
    elif s["controller_outage_steps"] > 0:
        print(f"  note: {sim} (not moved) had {s['controller_outage_steps']} outage steps ({s['first_controller_outage']})")
if problems:
    print("\n".join("  " + p for p in problems), file=sys.stderr)
    sys.exit(1)
print(f"  failover of {len(failover)} simulators, kill to first torque again: median {statistics.median(failover):.2f} s, "
      f"max {max(failover):.2f} s (outage time / pace {realtime:g})")
EOF
pass "every summary: its design's gain set; the ${#victims[@]} simulators of $VICTIM with an outage and a reconnection"

log "failover: $PASSED passed, 0 failed ($(( $(date +%s) - T0 )) s before the teardown)"
