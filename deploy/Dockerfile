# dsas images, built from the repository root:
#
#   docker build -f deploy/Dockerfile --target server -t dsas-server .    # the gain service (default target)
#   docker build -f deploy/Dockerfile --target client -t dsas-client .    # the `dsas` simulator
#   docker build -f deploy/Dockerfile --target proxy -t dsas-proxy .      # HAProxy in front of replicas
#
# With a registry, the builder stage compiles with rust:bookworm. Without one (deploy/make-base.sh makes
# the local base), it takes binaries built on the host instead:
#
#   deploy/make-base.sh
#   docker build -f deploy/Dockerfile --target server -t dsas-server \
#     --build-arg BASE_IMAGE=dsas-base:bookworm --build-arg PREBUILT=target/release .
#
# One builder stage for both routes, since the legacy builder (no BuildKit) builds every stage before the
# target: a stage that compiled or pulled would run even when unused. The runtime images are `scratch`
# plus a root filesystem that deploy/rootfs.sh assembles: the binary, the shared libraries ldd resolves
# (glibc, Debian's OpenBLAS, libgfortran), passwd/group with the user dsas (10001). No shell, no package
# manager; the health check is the server binary's own `healthcheck` subcommand. Each binary is run once
# chrooted into its root filesystem, so an image whose libraries are incomplete fails to build. The proxy
# image is Debian's HAProxy (from the base image, not built here) assembled the same way, with
# deploy/haproxy/haproxy.cfg.

ARG BASE_IMAGE=docker.io/library/rust:1.95-bookworm
# The legacy builder keeps every stage's steps as (untagged) cache images; a script that builds throwaway
# images sets this label on all of them, to remove them afterwards even after an interrupted build
# (tests/containers/e2e.sh). Empty by default.
ARG BUILD_LABEL=

FROM ${BASE_IMAGE} AS builder
# A directory of the build context holding dsas-server and dsas built on a Debian bookworm host (e.g.
# target/release or target/debug; the root .dockerignore lets only these binaries of target/ in).
# Empty: compile here (needs a Rust toolchain in BASE_IMAGE and Debian's apt sources).
ARG PREBUILT=
ARG BUILD_LABEL
LABEL org.dsas.build=${BUILD_LABEL}
COPY . /src
RUN set -eu; cd /src; \
    if [ -n "$PREBUILT" ]; then \
      bin="/src/$PREBUILT"; \
      for b in dsas-server dsas; do \
        [ -x "$bin/$b" ] || { echo "PREBUILT=$PREBUILT: no executable $b in the build context" >&2; exit 1; }; \
      done; \
    else \
      apt-get update; \
      DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends libopenblas-dev fonts-dejavu-core haproxy; \
      rm -rf /var/lib/apt/lists/*; \
      CARGO_PROFILE_RELEASE_DEBUG=0 cargo build --release --locked -p dsas-server -p dsas-client; \
      bin=/src/target/release; \
    fi; \
    sh deploy/rootfs.sh /rootfs/server "$bin/dsas-server"; \
    sh deploy/rootfs.sh /rootfs/client "$bin/dsas" /usr/share/fonts/truetype/dejavu/DejaVuSans.ttf; \
    sh deploy/rootfs.sh /rootfs/proxy /usr/sbin/haproxy; \
    chroot /rootfs/server /usr/local/bin/dsas-server --version; \
    chroot /rootfs/client /usr/local/bin/dsas --version; \
    chroot /rootfs/proxy /usr/local/bin/haproxy -v

# The simulator: `docker run --rm dsas-client run paper --server http://HOST:50051 --out /out`.
FROM scratch AS client
ARG BUILD_LABEL
LABEL org.dsas.build=${BUILD_LABEL}
COPY --from=builder /rootfs/client /
USER 10001:10001
WORKDIR /out
# Container logs are no terminal: no ANSI colours.
ENV NO_COLOR=1
ENTRYPOINT ["/usr/local/bin/dsas"]
CMD ["--help"]

# The proxy in front of server replicas (deploy/README.md, "Replicas behind a proxy"): gRPC on 50051,
# stats, Prometheus metrics and /healthz on 8404. Its configuration is read at start; mount another over
# /etc/haproxy/haproxy.cfg (the Kubernetes ConfigMap does) or set its environment knobs.
FROM scratch AS proxy
ARG BUILD_LABEL
LABEL org.dsas.build=${BUILD_LABEL}
COPY --from=builder /rootfs/proxy /
COPY deploy/haproxy/haproxy.cfg /etc/haproxy/haproxy.cfg
USER 10001:10001
EXPOSE 50051 8404
# SIGUSR1 is HAProxy's soft stop: stop listening, GOAWAY to clients, let open calls finish (at most
# hard-stop-after, 10 s). SIGTERM would cut every Step stream at once.
STOPSIGNAL SIGUSR1
ENTRYPOINT ["/usr/local/bin/haproxy", "-db", "-f", "/etc/haproxy/haproxy.cfg"]

# The gain service (last, so that it is the default target). The store lives on the volume; the gRPC and
# metrics listeners bind all interfaces of the container.
FROM scratch AS server
ARG BUILD_LABEL
LABEL org.dsas.build=${BUILD_LABEL}
COPY --from=builder /rootfs/server /
USER 10001:10001
ENV DSAS_LISTEN=0.0.0.0:50051 \
    DSAS_METRICS_LISTEN=0.0.0.0:9464 \
    DSAS_STORE=/var/lib/dsas/store \
    DSAS_HEALTHCHECK_ADDR=127.0.0.1:50051 \
    NO_COLOR=1
VOLUME /var/lib/dsas
EXPOSE 50051 9464
HEALTHCHECK --interval=10s --timeout=5s --start-period=5s --retries=3 \
    CMD ["/usr/local/bin/dsas-server", "healthcheck"]
ENTRYPOINT ["/usr/local/bin/dsas-server"]
