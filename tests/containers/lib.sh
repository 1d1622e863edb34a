# shellcheck shell=bash
# Shared by the containerised tests (e2e.sh, replicas.sh, failover.sh, scaling.sh, all.sh); sourced, not run. Each test sets TAG (its
# log prefix) before sourcing, then the globals the functions name: PROJECT, COMPOSE_FILES, LABEL_FILTER,
# IMAGES (every image it builds), BASE_IMAGE, CTX, OUT.

T0=$(date +%s)
PASSED=0
# The log goes to the script's own stdout and stderr (file descriptors 3 and 4), also from inside a
# command whose output is redirected or captured: a trap can run there.
exec 3>&1 4>&2
log() { printf '[%s %4ss] %s\n' "$TAG" "$(( $(date +%s) - T0 ))" "$*" >&3; }
fail() {
  printf '[%s %4ss] FAIL: %s\n' "$TAG" "$(( $(date +%s) - T0 ))" "$*" >&4
  exit 1
}
# pass MESSAGE: one check passed; FAIL_AFTER=N (the caller's knob) fails on purpose after the N-th.
pass() {
  PASSED=$((PASSED + 1))
  log "ok: $*"
  [ "${FAIL_AFTER:-}" != "$PASSED" ] || fail "induced failure after check $PASSED (FAIL_AFTER)"
}

# ct_bounded LIMIT SCRIPT [ARGS...]: skip (exit 0, one line "SKIP: ...") when there is no docker command
# or no engine answers; fail when the engine is hung or may not be used; otherwise re-run SCRIPT under
# timeout(1), which signals the whole process group, so that the script's EXIT trap tears its project
# down (within --kill-after). Returns (to the re-run script) when it already runs bounded.
ct_bounded() {
  local limit=$1 info rc
  shift
  [ "${DSAS_CT_BOUNDED:-}" != "$TAG" ] || return 0
  if ! command -v docker >/dev/null 2>&1; then
    echo "SKIP: no docker command on PATH: the containerised test $TAG needs a Docker engine"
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
    case $info in
      *[Pp]ermission\ denied*)
        echo "FAIL: there is a Docker engine but $(id -un) may not use it ($info)" >&2
        exit 1
        ;;
    esac
    echo "SKIP: no Docker engine ($info): the containerised test $TAG did not run"
    exit 0
  fi
  export DSAS_CT_BOUNDED=$TAG
  exec timeout --kill-after=90 "$limit" "$@"
}

ct_require() {
  local c
  for c in "$@"; do
    command -v "$c" >/dev/null 2>&1 || fail "$c is not installed"
  done
}

# ct_project BIN_DIR BASE_IMAGE COMPOSE_FILE...: a fresh project for this run: checks the binaries, names
# PROJECT (unique: the pid and the time) and its images SERVER_IMAGE, CLIENT_IMAGE, PROXY_IMAGE (IMAGES),
# makes OUT and CTX, and exports what the compose files read: the project name, the image tags, the
# server's (or proxy's) ports published on free loopback ports. compose() runs docker-compose on the
# files, bounded.
ct_project() {
  local bin_dir=$1 b
  BASE_IMAGE=$2
  shift 2
  for b in dsas-server dsas; do
    [ -x "$bin_dir/$b" ] || fail "$bin_dir/$b is missing: build first (cargo build --workspace --all-targets)"
  done
  PROJECT="dsas-$TAG-$$-$(date +%s)"
  if [ -n "${DSAS_CT_SHARED_IMAGES:-}" ]; then
    # Images built once for several tests (tests/containers/all.sh): used, not built, not removed here.
    read -r SERVER_IMAGE CLIENT_IMAGE PROXY_IMAGE <<<"$DSAS_CT_SHARED_IMAGES"
    IMAGES=()
  else
    SERVER_IMAGE="dsas-$TAG-server:$PROJECT"
    CLIENT_IMAGE="dsas-$TAG-client:$PROJECT"
    PROXY_IMAGE="dsas-$TAG-proxy:$PROJECT"
    IMAGES=("$SERVER_IMAGE" "$CLIENT_IMAGE" "$PROXY_IMAGE")
  fi
  OUT=$(mktemp -d "/tmp/dsas-$TAG.XXXXXX")
  CTX=$(mktemp -d "/tmp/dsas-$TAG-context.XXXXXX")
  COMPOSE_FILES=()
  for b in "$@"; do COMPOSE_FILES+=(-f "$b"); done
  LABEL_FILTER="label=com.docker.compose.project=$PROJECT"
  export COMPOSE_PROJECT_NAME=$PROJECT
  unset COMPOSE_PROFILES COMPOSE_FILE
  export DSAS_SERVER_IMAGE=$SERVER_IMAGE DSAS_CLIENT_IMAGE=$CLIENT_IMAGE DSAS_PROXY_IMAGE=$PROXY_IMAGE
  export DSAS_GRPC_PUBLISH=127.0.0.1: DSAS_METRICS_PUBLISH=127.0.0.1:
}
compose() { timeout 120 docker-compose "${COMPOSE_FILES[@]}" --ansi never "$@"; }

# ct_build BIN_DIR TARGET=IMAGE...: the images of deploy/Dockerfile from the dev or release binaries in
# BIN_DIR, on the local base BASE_IMAGE (deploy/make-base.sh, kept between runs as the cache), in the
# order given (the legacy builder builds every stage before the target: client, proxy, server builds
# each stage once). The build context is what the builder stage's prebuilt branch reads (deploy/rootfs.sh
# and the two binaries, in bin/; the proxy stage's configuration), the binaries already stripped of
# debug info as rootfs.sh would strip them. The repository root as context (deploy/README.md) would send
# the unstripped binaries, and those of target/release too when they exist (170 to 340 MB): 6 to 10 s
# more on this machine's fuse-overlayfs. Every image and step image carries the label
# org.dsas.build=PROJECT, so that ct_teardown removes them even after an interrupted build.
ct_build() {
  local bin_dir=$1 b spec target image user
  shift
  if [ -n "${DSAS_CT_SHARED_IMAGES:-}" ]; then
    for image in $DSAS_CT_SHARED_IMAGES; do
      docker image inspect "$image" >/dev/null 2>&1 || fail "shared image $image is missing"
    done
    log "shared images ready ($DSAS_CT_SHARED_IMAGES)"
    return 0
  fi
  timeout 300 "$ROOT/deploy/make-base.sh" "$BASE_IMAGE" || fail "deploy/make-base.sh $BASE_IMAGE"
  log "base image $BASE_IMAGE ready"
  mkdir -p "$CTX/deploy/haproxy" "$CTX/bin"
  cp "$ROOT/deploy/rootfs.sh" "$CTX/deploy/"
  cp "$ROOT/deploy/haproxy/haproxy.cfg" "$CTX/deploy/haproxy/"
  for b in dsas-server dsas; do
    strip --strip-debug -o "$CTX/bin/$b" "$bin_dir/$b" 2>/dev/null || cp "$bin_dir/$b" "$CTX/bin/$b"
  done
  for spec in "$@"; do
    target=${spec%%=*}
    image=${spec#*=}
    timeout 300 docker build -q --force-rm -f "$ROOT/deploy/Dockerfile" --target "$target" -t "$image" \
      --build-arg BASE_IMAGE="$BASE_IMAGE" --build-arg PREBUILT=bin --build-arg BUILD_LABEL="$PROJECT" "$CTX" \
      >/dev/null 2>"$OUT/build.err" \
      || { grep -v -e DEPRECATED -e buildx -e '^ *$' "$OUT/build.err" >&2; fail "docker build of the $target image"; }
    user=$(docker image inspect -f '{{.Config.User}}' "$image")
    [ "$user" = 10001:10001 ] || fail "$image runs as '$user', not the unprivileged 10001:10001"
  done
}

# ct_size IMAGE: its size in MB.
ct_size() { docker image inspect -f '{{.Size}}' "$1" | awk '{printf "%.0f MB", $1/1e6}'; }

# ct_cid SERVICE: the id of the project's container of SERVICE (without docker-compose: each of its calls
# costs about a second).
ct_cid() { docker ps -aq --filter "$LABEL_FILTER" --filter "label=com.docker.compose.service=$1"; }

# ct_port CONTAINER PORT: the loopback host address:port that PORT/tcp of CONTAINER is published on.
ct_port() {
  docker port "$1" "$2/tcp" | grep -m1 '^127\.0\.0\.1:' || fail "port $2 of $1 is not published on loopback"
}

# ct_metric URL NAME: the sum over the series of NAME (counters and gauges) at the Prometheus text URL,
# or empty when it cannot be read.
ct_metric() {
  curl -fsS --max-time 5 "$1" 2>/dev/null |
    awk -v n="$2" '$1 == n || index($1, n "{") == 1 { s += $2; f = 1 } END { if (f) printf "%.0f\n", s }'
}

# ct_wait_healthy CONTAINER SECONDS: until Docker reports it healthy; fails if it stops or times out.
ct_wait_healthy() {
  local cid=$1 deadline=$(( $(date +%s) + $2 )) st
  while :; do
    st=$(docker inspect -f '{{.State.Status}} {{.State.Health.Status}}' "$cid")
    case $st in
      "running healthy") return 0 ;;
      running*) ;;
      *) fail "container $cid is '$st'" ;;
    esac
    [ "$(date +%s)" -lt "$deadline" ] || fail "container $cid not healthy after $2 s ($st)"
    sleep 0.5
  done
}

# ct_host_synth_start D PROBLEM_JSON: OUT/problem-D.json, and its gain set synthesised on the host in the
# background into OUT/gain-set-D.json (SYNTH_PID[D]); ct_host_synth_wait D fails if that synthesis did.
# The host synthesis runs without the caller's OpenBLAS variables (OPENBLAS_CORETYPE, ...), which do not
# reach the containers: a synthesis is bit for bit the same only with the same BLAS kernels (this machine
# sets OPENBLAS_CORETYPE=Haswell; left to detect the CPU, OpenBLAS takes its SkylakeX kernels here, and the
# gamma of design a moves from 5.458680e-2 to 5.458707e-2: docs/theorem1.md, "Reproducibility").
declare -A SYNTH_PID=()
ct_host_synth_start() {
  local unset=() v
  for v in $(compgen -e); do
    case $v in OPENBLAS_* | GOTO_* | OMP_*) unset+=(-u "$v") ;; esac
  done
  echo "$2" >"$OUT/problem-$1.json"
  env "${unset[@]}" "$BIN_DIR/dsas" synth --local --problem "$OUT/problem-$1.json" --out "$OUT/gain-set-$1.json" \
    >"$OUT/host-synth-$1.log" 2>&1 &
  SYNTH_PID[$1]=$!
}
ct_host_synth_wait() {
  wait "${SYNTH_PID[$1]}" || { cat "$OUT/host-synth-$1.log" >&2; fail "host synthesis of design $1"; }
}

# ct_find_replica NAME: its container CID[NAME] and metrics URL METRICS[NAME] (again after it is replaced).
ct_find_replica() {
  CID[$1]=$(ct_cid "$1")
  [ -n "${CID[$1]}" ] || fail "no container for $1"
  METRICS[$1]="http://$(ct_port "${CID[$1]}" 9464)/metrics"
}

# ct_total METRIC REPLICA...: the sum of METRIC over the replicas named, from METRICS[REPLICA] (fails if
# one cannot be read).
ct_total() {
  local m=$1 r v s=0
  shift
  for r in "$@"; do
    v=$(ct_metric "${METRICS[$r]}" "$m")
    [ -n "$v" ] || fail "$m of $r cannot be read"
    s=$((s + v))
  done
  echo $s
}

# ct_replicas_up: the replicas REPLICAS started and healthy, then the proxy (service "server"): PROXY,
# PROXY_GRPC, PROXY_MONITOR, every replica UP L7OK by its check.
ct_replicas_up() {
  local r
  log "starting project $PROJECT: ${REPLICAS[*]}, then the proxy"
  compose up -d --no-build "${REPLICAS[@]}" >/dev/null 2>&1 || fail "docker-compose up replicas"
  for r in "${REPLICAS[@]}"; do ct_find_replica "$r"; done
  for r in "${REPLICAS[@]}"; do ct_wait_healthy "${CID[$r]}" 60; done
  compose up -d --no-build --no-deps server >/dev/null 2>&1 || fail "docker-compose up server (the proxy)"
  PROXY=$(ct_cid server)
  [ -n "$PROXY" ] || fail "no proxy container"
  PROXY_GRPC=$(ct_port "$PROXY" 50051)
  PROXY_MONITOR=$(ct_port "$PROXY" 9464)
  for r in "${REPLICAS[@]}"; do ct_wait_proxy_state "$r" "^UP L7OK$" 30 >/dev/null; done
}

# ct_proxy_state NAME: the view of replica NAME by the proxy whose monitor is at PROXY_MONITOR, from its
# CSV statistics, "status check_status": "UP L7OK"; "DOWN L7RSP" (a wrong answer), "DOWN L7TOUT" (none),
# "DOWN L4CON" (refused); "MAINT (resolution)" for a name that does not resolve; "UP 1/2 ..." and
# "DOWN 1/2 ..." on the way.
ct_proxy_state() {
  curl -fsS --max-time 5 "http://$PROXY_MONITOR/stats;csv" 2>/dev/null |
    awk -F, -v s="$1" '$1 == "replicas" && $2 == s { print $18 ($37 == "" ? "" : " " $37) }'
}
# ct_wait_proxy_state NAME REGEX SECONDS: until the proxy's view of NAME matches the extended REGEX;
# prints the seconds it took.
ct_wait_proxy_state() {
  local t0 deadline st
  t0=$(date +%s.%N)
  deadline=$(( $(date +%s) + $3 ))
  while :; do
    st=$(ct_proxy_state "$1")
    [[ ! $st =~ $2 ]] || break
    [ "$(date +%s)" -lt "$deadline" ] || fail "the proxy shows $1 as '$st' after $3 s, not $2"
    sleep 0.1
  done
  awk -v a="$t0" -v b="$(date +%s.%N)" 'BEGIN { printf "%.1f", b - a }'
}
# ct_teardown: the project's containers (killed: the run is over, nothing to drain), what compose made
# for it, anything left with its label, its images and every step image of their build, its build
# context. The base image stays: it is the cache of deploy/make-base.sh.
ct_teardown() {
  local left
  log "tearing down $PROJECT"
  left=$(timeout 30 docker ps -aq --filter "$LABEL_FILTER" 2>/dev/null)
  [ -z "$left" ] || timeout 60 docker rm -f -v $left >/dev/null 2>&1
  timeout 60 docker-compose "${COMPOSE_FILES[@]}" --ansi never down --volumes --remove-orphans --timeout 1 \
    >/dev/null 2>&1 || log "warning: docker-compose down failed"
  left=$(timeout 30 docker ps -aq --filter "$LABEL_FILTER" 2>/dev/null)
  [ -z "$left" ] || timeout 60 docker rm -f -v $left >/dev/null 2>&1
  left=$(timeout 30 docker volume ls -q --filter "$LABEL_FILTER" 2>/dev/null)
  [ -z "$left" ] || timeout 30 docker volume rm -f $left >/dev/null 2>&1
  left=$(timeout 30 docker network ls -q --filter "$LABEL_FILTER" 2>/dev/null)
  [ -z "$left" ] || timeout 30 docker network rm $left >/dev/null 2>&1
  [ ${#IMAGES[@]} = 0 ] || timeout 60 docker rmi "${IMAGES[@]}" >/dev/null 2>&1
  timeout 60 docker image prune -f --filter "label=org.dsas.build=$PROJECT" >/dev/null 2>&1
  rm -rf "$CTX"
}

# ct_traps KEEP: on every exit (success, failure, SIGTERM from the bound, ^C): the script's on_failure RC
# (if it defines one) when the exit is not 0, its background jobs ended, ct_teardown, and OUT removed
# unless KEEP is set.
ct_traps() {
  CT_KEEP=$1
  trap ct_cleanup EXIT
  trap 'exit 130' INT
  trap 'log "timed out or terminated"; exit 124' TERM
}
ct_cleanup() {
  local rc=$? left
  trap - EXIT INT TERM
  set +e
  left=$(jobs -p)
  [ -z "$left" ] || kill $left 2>/dev/null
  if [ $rc != 0 ] && declare -F on_failure >/dev/null; then on_failure "$rc"; fi
  ct_teardown
  ct_remove_out "$CT_KEEP"
  log "done ($(( $(date +%s) - T0 )) s in all)"
  exit $rc
}

# ct_remove_out KEEP: remove OUT unless KEEP is set. Containers wrote there as uid 10001: without root,
# their files are handed back through a container first.
ct_remove_out() {
  if [ -n "$1" ]; then
    log "output kept in $OUT"
    return 0
  fi
  if [ "$(id -u)" != 0 ] && [ -n "$(find "$OUT" ! -user "$(id -u)" -print -quit 2>/dev/null)" ]; then
    timeout 60 docker run --rm --network none -v "$OUT:/o" "$BASE_IMAGE" chown -R "$(id -u):$(id -g)" /o \
      >/dev/null 2>&1
  fi
  rm -rf "$OUT" || log "warning: could not remove $OUT"
}
