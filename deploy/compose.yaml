# dsas on one Docker host: the gain service with its store on a named volume, and a fleet of eight
# simulators running the paper's three scenarios against it over the compose network. docker-compose 1.29
# or `docker compose` v2; from the repository root:
#
#   docker-compose -f deploy/compose.yaml build      # or build the images as deploy/README.md says
#   docker-compose -f deploy/compose.yaml up
#
# The summaries land in the volume sim-out (or in the host directory DSAS_OUT, which must be writable by
# uid 10001), one directory per simulator: /out/simN/<scenario>/summary.json.
#
# Knobs (environment): DSAS_SERVER_IMAGE, DSAS_CLIENT_IMAGE (the tags); DSAS_BASE_IMAGE, DSAS_PREBUILT
# (build arguments, see deploy/Dockerfile); DSAS_GRPC_PUBLISH, DSAS_METRICS_PUBLISH (host side of the
# published ports, loopback by default; "127.0.0.1:" picks a free port); DSAS_RUN_ARGS (more options of
# `dsas run`, e.g. "--realtime 5 --no-plots"); DSAS_FLEET_ARGS (more options of `dsas fleet`); DSAS_OUT.

x-simulator: &simulator
  image: ${DSAS_CLIENT_IMAGE:-dsas-client:latest}
  build:
    context: ..
    dockerfile: deploy/Dockerfile
    target: client
    args:
      BASE_IMAGE: ${DSAS_BASE_IMAGE:-docker.io/library/rust:1.95-bookworm}
      PREBUILT: ${DSAS_PREBUILT:-}
  depends_on:
    server:
      condition: service_healthy
  volumes:
    - ${DSAS_OUT:-sim-out}:/out
  restart: "no"

services:
  server:
    image: ${DSAS_SERVER_IMAGE:-dsas-server:latest}
    build:
      context: ..
      dockerfile: deploy/Dockerfile
      target: server
      args:
        BASE_IMAGE: ${DSAS_BASE_IMAGE:-docker.io/library/rust:1.95-bookworm}
        PREBUILT: ${DSAS_PREBUILT:-}
    volumes:
      - store:/var/lib/dsas
    ports:
      - "${DSAS_GRPC_PUBLISH:-127.0.0.1:50051}:50051"
      - "${DSAS_METRICS_PUBLISH:-127.0.0.1:9464}:9464"
    healthcheck:
      test: ["CMD", "/usr/local/bin/dsas-server", "healthcheck"]
      interval: 2s
      timeout: 5s
      retries: 5
      start_period: 5s
    # SIGTERM: NOT_SERVING, streams end, the store is flushed; the server's own grace is 10 s.
    stop_grace_period: 15s
    restart: "no"

  sim1:
    <<: *simulator
    command: run paper --server http://server:50051 --out /out/sim1 --quiet ${DSAS_RUN_ARGS:-}
  sim2:
    <<: *simulator
    command: run paper --server http://server:50051 --out /out/sim2 --quiet ${DSAS_RUN_ARGS:-}
  sim3:
    <<: *simulator
    command: run paper --server http://server:50051 --out /out/sim3 --quiet ${DSAS_RUN_ARGS:-}
  sim4:
    <<: *simulator
    command: run paper --server http://server:50051 --out /out/sim4 --quiet ${DSAS_RUN_ARGS:-}
  sim5:
    <<: *simulator
    command: run paper --server http://server:50051 --out /out/sim5 --quiet ${DSAS_RUN_ARGS:-}
  sim6:
    <<: *simulator
    command: run paper --server http://server:50051 --out /out/sim6 --quiet ${DSAS_RUN_ARGS:-}
  sim7:
    <<: *simulator
    command: run paper --server http://server:50051 --out /out/sim7 --quiet ${DSAS_RUN_ARGS:-}
  sim8:
    <<: *simulator
    command: run paper --server http://server:50051 --out /out/sim8 --quiet ${DSAS_RUN_ARGS:-}

  # `--profile mixed` (or COMPOSE_PROFILES=mixed): one more container, a `dsas fleet` of two simulators in
  # one process driving two vehicles (Table 1 and Table 1 + 100 kg), so that two distinct gain sets are
  # in play; one wind gust each, summaries under /out/fleet/client-NNN/, the fleet report on stdout.
  fleet:
    <<: *simulator
    profiles: ["mixed"]
    command: fleet --server http://server:50051 --clients 2 --vehicles 2 --scenario wind-gust --out /out/fleet --json --quiet ${DSAS_FLEET_ARGS:-}

volumes:
  store:
  sim-out:
