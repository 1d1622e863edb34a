# HAProxy in front of the dsas-server replicas (deploy/k8s/dsas-server.yaml): routes every gRPC call by its
# gain-set key onto a consistent-hash ring of the ready replicas, which it finds as the addresses of the
# headless Service dsas-server-peers and checks with grpc.health.v1 itself. See deploy/README.md
# ("Replicas behind a proxy").
#
#   kubectl apply -f deploy/k8s/dsas-server.yaml -f deploy/k8s/dsas-proxy.yaml
#   # clients: http://dsas-proxy:50051; stats: kubectl port-forward svc/dsas-proxy 8404, /stats
#
# The image is the `proxy` target of deploy/Dockerfile. The ConfigMap below is deploy/haproxy/haproxy.cfg
# verbatim (tools/configmap_sync.py checks it in `make test`); edit that file and copy it here.
apiVersion: v1
kind: ConfigMap
metadata:
  name: dsas-proxy
  labels:
    app.kubernetes.io/name: dsas-proxy
data:
  haproxy.cfg: |
    # HAProxy (Debian bookworm's 2.6) in front of dsas-server replicas: gRPC over HTTP/2 cleartext (h2c) on
    # both sides, each request routed by its gain-set key onto a consistent-hash ring of the replicas that
    # pass a grpc.health.v1 check. deploy/README.md ("Replicas behind a proxy") says how and why.
    #
    #   haproxy -db -f deploy/haproxy/haproxy.cfg       # the proxy image's command (user 10001, no root needed)
    #
    # Environment (each has a default):
    #   DSAS_PROXY_LISTEN        gRPC listener, default :50051
    #   DSAS_PROXY_STATS_LISTEN  HTTP/1.1 listener of /stats (HTML; /stats;csv), /metrics (Prometheus) and
    #                            /healthz (200 while at least one replica is up, else 503), default :8404
    #   DSAS_REPLICAS_DNS        set: the replicas are every address of this DNS name (a Kubernetes headless
    #                            Service), in DSAS_REPLICA_SLOTS slots (default 8; free slots stay in MAINT)
    #   DSAS_REPLICA1..3         unset DSAS_REPLICAS_DNS: three named replicas, host:port, default
    #                            replica1:50051 .. replica3:50051 (deploy/compose.replicas.yaml)
    #   DSAS_PROXY_THREADS       unset: one thread per CPU HAProxy may run on

    global
        log stdout format raw local0 info
        # Threads: HAProxy starts one per CPU it may run on, which in a container is every CPU of the host
        # whatever its CPU limit; DSAS_PROXY_THREADS sets the number (Kubernetes: the limit).
    .if defined(DSAS_PROXY_THREADS)
        nbthread "${DSAS_PROXY_THREADS}"
    .endif
        # SIGUSR1 (the image's STOPSIGNAL): stop listening, send GOAWAY, let open streams finish; then stop.
        hard-stop-after 10s

    resolvers dns
        # Docker's embedded DNS (127.0.0.11) in compose, the cluster DNS in Kubernetes.
        parse-resolv-conf
        resolve_retries 2
        timeout resolve 1s
        timeout retry 1s
        # A replica whose name stops resolving (container removed, pod gone) leaves the ring within 2 s.
        hold valid 2s
        hold obsolete 2s
        hold nx 2s
        hold timeout 2s
        accepted_payload_size 8192

    defaults
        mode http
        log global
        option httplog
        timeout connect 2s
        # Unary calls wait for syntheses (tens of seconds each, queued behind others); a Step stream sends
        # a message per control sample. 10 minutes of silence on either side ends a call.
        timeout client 10m
        timeout server 10m
        timeout check 1s
        # A request that cannot be connected to its replica (it just died, and the checks have not taken it
        # out yet) is retried, at most twice, each time on another replica: the next one of the ring.
        retries 2
        option redispatch 1

    frontend grpc
        bind "${DSAS_PROXY_LISTEN-:50051}" proto h2
        # The routing key: the id of the call's Theorem 1 problem, sent by the client in the metadata header
        # dsas-routing-key (planned, deploy/README.md); without it (grpcurl by hand, today's clients) the
        # client's address, so that all calls of one client still go to one replica.
        http-request set-var(txn.route) req.hdr(dsas-routing-key)
        http-request set-var(txn.route) src if !{ var(txn.route) -m found }
        http-request capture req.hdr(dsas-routing-key) len 64
        default_backend replicas

    backend replicas
        balance hash var(txn.route)
        # Consistent: a replica that goes down or comes back moves only its own keys. The ring is built from
        # the servers' ids (1, 2, 3, ... in the order below), not their addresses.
        hash-type consistent

        # The health check: one grpc.health.v1.Health/Check call for the service dsas.v1.SharedControl over
        # HTTP/2 cleartext, written out as the bytes of its frames. `option httpchk` can send HTTP/2, but
        # its request body is a C string and cuts off at the first NUL byte, and every gRPC message starts
        # with four of them (tested: the replica answers grpc-status 13, "Missing request message"). A
        # tcp-check sends hexadecimal and matches bytes, NULs included:
        option tcp-check
        tcp-check connect
        # the client connection preface, then an empty SETTINGS frame
        tcp-check send-binary 505249202a20485454502f322e300d0a0d0a534d0d0a0d0a000000040000000000
        # HEADERS, stream 1, END_HEADERS, HPACK without Huffman coding or indexing:
        #   :method POST, :scheme http (static table 3, 6), :path /grpc.health.v1.Health/Check,
        #   content-type application/grpc, te trailers
        tcp-check send-binary 0000400104000000018386041c2f677270632e6865616c74682e76312e4865616c74682f436865636b0f10106170706c69636174696f6e2f677270630002746508747261696c657273
        # DATA, stream 1, END_STREAM: the gRPC message (flag 0, length 23) HealthCheckRequest{service:
        # "dsas.v1.SharedControl"} (field 1, length 21)
        tcp-check send-binary 00001c00010000000100000000170a15647361732e76312e536861726564436f6e74726f6c
        # GOAWAY (last stream 0, NO_ERROR): the replica answers stream 1, then closes the connection, so an
        # answer without the expected bytes fails the check at once instead of at `timeout check`.
        tcp-check send-binary 0000080700000000000000000000000000
        # Up only if the reply carries the message HealthCheckResponse{status: SERVING}: flag 0, length 2,
        # field 1 = 1. NOT_SERVING is ...020802, an unknown service a trailers-only grpc-status 5, neither
        # matches; no answer within `timeout check` (a hung replica) fails too.
        tcp-check expect binary 00000000020801

        # Every second; two failures take a replica out, two successes bring it back.
        default-server proto h2 check inter 1s fastinter 500ms downinter 1s fall 2 rise 2 resolvers dns resolve-prefer ipv4
    .if defined(DSAS_REPLICAS_DNS)
        server-template replica "1-${DSAS_REPLICA_SLOTS-8}" "${DSAS_REPLICAS_DNS}:50051" init-addr none
    .else
        # Named replicas: a replica that is replaced comes back under its name, at its place on the ring.
        server replica1 "${DSAS_REPLICA1-replica1:50051}" init-addr last,libc,none
        server replica2 "${DSAS_REPLICA2-replica2:50051}" init-addr last,libc,none
        server replica3 "${DSAS_REPLICA3-replica3:50051}" init-addr last,libc,none
    .endif

    frontend monitor
        bind "${DSAS_PROXY_STATS_LISTEN-:8404}"
        # Probes and scrapes are not logged.
        http-request set-log-level silent
        # Readiness of the proxy itself (Kubernetes httpGet probe): 503 while no replica is up.
        monitor-uri /healthz
        monitor fail if { nbsrv(replicas) lt 1 }
        http-request use-service prometheus-exporter if { path /metrics }
        stats enable
        stats uri /stats
        stats refresh 5s
---
apiVersion: apps/v1
kind: Deployment
metadata:
  name: dsas-proxy
  labels:
    app.kubernetes.io/name: dsas-proxy
spec:
  # One proxy. The ring is built from server ids, and the ids are slots that each proxy fills from DNS
  # answers in the order they come: two proxies could send one key to two replicas. Today's clients send
  # Synthesize and then Step for a key, and a replica that did not synthesise it answers the Step NOT_FOUND
  # (until phase 2: deploy/README.md), so both calls must meet on one replica. A failed proxy is replaced
  # in seconds; the clients reconnect as they do after a server failure.
  replicas: 1
  selector:
    matchLabels:
      app.kubernetes.io/name: dsas-proxy
  strategy:
    # Never two at once (see above); a rollout costs the clients one reconnection.
    type: Recreate
  template:
    metadata:
      labels:
        app.kubernetes.io/name: dsas-proxy
      annotations:
        prometheus.io/scrape: "true"
        prometheus.io/port: "8404"
        prometheus.io/path: /metrics
        # Rolls the pod when the configuration changes: bump it with the ConfigMap.
        dsas.org/config-revision: "1"
    spec:
      # The image's STOPSIGNAL is SIGUSR1 (soft stop: GOAWAY, open streams finish, hard-stop-after 10 s).
      terminationGracePeriodSeconds: 15
      automountServiceAccountToken: false
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        runAsGroup: 10001
        seccompProfile:
          type: RuntimeDefault
      containers:
        - name: haproxy
          image: dsas-proxy:latest
          imagePullPolicy: IfNotPresent
          ports:
            - name: grpc
              containerPort: 50051
            - name: monitor
              containerPort: 8404
          env:
            - name: POD_NAMESPACE
              valueFrom:
                fieldRef:
                  fieldPath: metadata.namespace
            # HAProxy's resolver does not apply the search domains of resolv.conf: a full name.
            - name: DSAS_REPLICAS_DNS
              value: dsas-server-peers.$(POD_NAMESPACE).svc.cluster.local
            # Slots for replicas (free ones stay in maintenance): at least the Deployment's replicas
            # plus its maxSurge.
            - name: DSAS_REPLICA_SLOTS
              value: "8"
            # As many threads as the CPU limit.
            - name: DSAS_PROXY_THREADS
              value: "2"
          resources:
            requests:
              cpu: 250m
              memory: 64Mi
            limits:
              cpu: "2"
              memory: 256Mi
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            capabilities:
              drop: ["ALL"]
          # Ready while at least one replica passes the proxy's own check (/healthz is 503 otherwise).
          readinessProbe:
            httpGet:
              path: /healthz
              port: monitor
            periodSeconds: 2
            failureThreshold: 2
          # Alive while it accepts connections (no replica is not the proxy's fault: no restart).
          livenessProbe:
            tcpSocket:
              port: grpc
            periodSeconds: 10
            failureThreshold: 3
          volumeMounts:
            - name: config
              mountPath: /etc/haproxy
              readOnly: true
      volumes:
        - name: config
          configMap:
            name: dsas-proxy
---
apiVersion: v1
kind: Service
metadata:
  name: dsas-proxy
  labels:
    app.kubernetes.io/name: dsas-proxy
spec:
  selector:
    app.kubernetes.io/name: dsas-proxy
  ports:
    - name: grpc
      port: 50051
      targetPort: grpc
      appProtocol: kubernetes.io/h2c
    - name: monitor
      port: 8404
      targetPort: monitor
