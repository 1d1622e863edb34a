#!/usr/bin/env bash
# The containerised tests of `make test`, in order (e2e.sh, replicas.sh, failover.sh), on images built
# once for all three (each test alone builds its own: about 25 s each on this machine). The images carry
# this run's label and are removed on every exit, as each test removes its own.
#
#   tests/containers/all.sh       # uses the binaries in target/debug (cargo build --workspace)
#
# Environment: DSAS_CT_BIN_DIR (default target/debug), DSAS_CT_TIMEOUT (the whole run, s, default
# 1500), DSAS_CT_BASE_IMAGE (default dsas-base:bookworm). Skips (exit 0) only without a Docker engine.
set -euo pipefail

ROOT=$(cd "$(dirname "$0")/../.." && pwd)
cd "$ROOT"
TAG=images
# shellcheck source=tests/containers/lib.sh
. "$ROOT/tests/containers/lib.sh"
ct_bounded "${DSAS_CT_TIMEOUT:-1500}" "$0" "$@"

BIN_DIR=${DSAS_CT_BIN_DIR:-target/debug}
ct_project "$BIN_DIR" "${DSAS_CT_BASE_IMAGE:-dsas-base:bookworm}" "$ROOT/deploy/compose.yaml"
ct_traps ""
ct_build "$BIN_DIR" client="$CLIENT_IMAGE" proxy="$PROXY_IMAGE" server="$SERVER_IMAGE"
log "images built for the container tests ($(ct_size "$SERVER_IMAGE") server, $(ct_size "$CLIENT_IMAGE") client, $(ct_size "$PROXY_IMAGE") proxy)"
export DSAS_CT_SHARED_IMAGES="$SERVER_IMAGE $CLIENT_IMAGE $PROXY_IMAGE"
for t in e2e replicas failover; do
  "$ROOT/tests/containers/$t.sh" || fail "tests/containers/$t.sh"
done
log "all container tests passed"
