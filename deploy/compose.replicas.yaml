# Two server replicas behind the one name "server", on top of deploy/compose.yaml:
#
#   docker-compose -f deploy/compose.yaml -f deploy/compose.replicas.yaml up
#
# server2 joins the compose network under the alias "server", so Docker's DNS answers that name with
# both containers (in rotating order) and each simulator's connection lands on one of them. Each replica
# has its own store (sled locks its directory: never one volume for two servers) and synthesises a gain
# set the first time it is asked for it: with plain DNS balancing, one synthesis per key *per replica*.
# Routing by key (consistent hashing on the gain-set id, deploy/README.md) brings that back to one.
x-after-both: &after-both
  depends_on:
    server:
      condition: service_healthy
    server2:
      condition: service_healthy

services:
  sim1: *after-both
  sim2: *after-both
  sim3: *after-both
  sim4: *after-both
  sim5: *after-both
  sim6: *after-both
  sim7: *after-both
  sim8: *after-both
  fleet: *after-both
  server2:
    image: ${DSAS_SERVER_IMAGE:-dsas-server:latest}
    volumes:
      - store2:/var/lib/dsas
    ports:
      - "${DSAS_METRICS2_PUBLISH:-127.0.0.1:9465}:9464"
    healthcheck:
      test: ["CMD", "/usr/local/bin/dsas-server", "healthcheck"]
      interval: 2s
      timeout: 5s
      retries: 5
      start_period: 5s
    stop_grace_period: 15s
    restart: "no"
    networks:
      default:
        aliases: [server]

volumes:
  store2:
