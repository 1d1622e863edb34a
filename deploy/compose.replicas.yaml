# Three server replicas behind HAProxy, on top of deploy/compose.yaml:
#
#   docker-compose -f deploy/compose.yaml -f deploy/compose.replicas.yaml build
#   docker-compose -f deploy/compose.yaml -f deploy/compose.replicas.yaml up
#
# The service "server" becomes the proxy (the `proxy` target of deploy/Dockerfile, deploy/haproxy/
# haproxy.cfg): the simulators keep talking to http://server:50051, and what answers is HAProxy, which
# routes each call by its gain-set key (the dsas-routing-key header, or the client's address while
# clients send none) onto a consistent-hash ring of replica1..replica3 and takes a replica out when its
# grpc.health.v1 check fails. Each replica has its own store volume (sled locks its directory: never
# one volume for two servers); a replica that is replaced comes back under its name, at its place on the
# ring, with its store. Each replica knows the others (DSAS_PEERS, itself skipped by DSAS_PEER_SELF): a
# miss is fetched from a peer before it is synthesised, and each synthesis is copied to one peer, so a
# dead replica's keys are filled, not synthesised again, by their new owner. deploy/README.md, "Replicas
# behind a proxy".
#
# Published on loopback: the proxy's gRPC on DSAS_GRPC_PUBLISH (127.0.0.1:50051) and its /stats,
# /metrics and /healthz on DSAS_METRICS_PUBLISH (127.0.0.1:9464); each replica's gRPC and metrics on
# DSAS_REPLICAn_GRPC_PUBLISH (127.0.0.1:5005{2,3,4}) and DSAS_REPLICAn_METRICS_PUBLISH
# (127.0.0.1:946{5,6,7}), to reach one replica directly. DSAS_PROXY_IMAGE is the proxy's tag.
x-replica: &replica
  image: ${DSAS_SERVER_IMAGE:-dsas-server:latest}
  healthcheck:
    test: ["CMD", "/usr/local/bin/dsas-server", "healthcheck"]
    interval: 2s
    timeout: 5s
    retries: 5
    start_period: 5s
  stop_grace_period: 15s
  restart: "no"

x-peers: &peers
  DSAS_PEERS: http://replica1:50051,http://replica2:50051,http://replica3:50051

x-after-replicas: &after-replicas
  depends_on:
    server:
      condition: service_healthy
    replica1:
      condition: service_healthy
    replica2:
      condition: service_healthy
    replica3:
      condition: service_healthy

services:
  server:
    image: ${DSAS_PROXY_IMAGE:-dsas-proxy:latest}
    build:
      target: proxy
    environment:
      # The monitor listener on the port compose.yaml publishes for metrics.
      DSAS_PROXY_STATS_LISTEN: ":9464"
    # No store: the proxy keeps nothing (this replaces compose.yaml's mount of the volume "store").
    volumes:
      - type: tmpfs
        target: /var/lib/dsas
    # compose.yaml's check runs dsas-server, which this image does not have. This one only says that
    # HAProxy runs and its configuration parses (the image has no HTTP client to ask /healthz, which
    # the Kubernetes readiness probe uses: 503 while no replica is up).
    healthcheck:
      test: ["CMD", "/usr/local/bin/haproxy", "-c", "-q", "-f", "/etc/haproxy/haproxy.cfg"]
    depends_on:
      replica1:
        condition: service_healthy
      replica2:
        condition: service_healthy
      replica3:
        condition: service_healthy
    # SIGUSR1 (the image's STOPSIGNAL) drains within hard-stop-after (10 s).
    stop_grace_period: 12s

  replica1:
    <<: *replica
    environment:
      <<: *peers
      DSAS_PEER_SELF: replica1:50051
    build:
      context: ..
      dockerfile: deploy/Dockerfile
      target: server
      args:
        BASE_IMAGE: ${DSAS_BASE_IMAGE:-docker.io/library/rust:1.95-bookworm}
        PREBUILT: ${DSAS_PREBUILT:-}
    volumes:
      - store1:/var/lib/dsas
    ports:
      - "${DSAS_REPLICA1_GRPC_PUBLISH:-127.0.0.1:50052}:50051"
      - "${DSAS_REPLICA1_METRICS_PUBLISH:-127.0.0.1:9465}:9464"
  replica2:
    <<: *replica
    environment:
      <<: *peers
      DSAS_PEER_SELF: replica2:50051
    volumes:
      - store2:/var/lib/dsas
    ports:
      - "${DSAS_REPLICA2_GRPC_PUBLISH:-127.0.0.1:50053}:50051"
      - "${DSAS_REPLICA2_METRICS_PUBLISH:-127.0.0.1:9466}:9464"
  replica3:
    <<: *replica
    environment:
      <<: *peers
      DSAS_PEER_SELF: replica3:50051
    volumes:
      - store3:/var/lib/dsas
    ports:
      - "${DSAS_REPLICA3_GRPC_PUBLISH:-127.0.0.1:50054}:50051"
      - "${DSAS_REPLICA3_METRICS_PUBLISH:-127.0.0.1:9467}:9464"

  sim1: *after-replicas
  sim2: *after-replicas
  sim3: *after-replicas
  sim4: *after-replicas
  sim5: *after-replicas
  sim6: *after-replicas
  sim7: *after-replicas
  sim8: *after-replicas
  fleet: *after-replicas

volumes:
  store1:
  store2:
  store3:
