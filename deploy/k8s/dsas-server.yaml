# dsas-server on Kubernetes (>= 1.24 for the native gRPC probes): a Deployment of interchangeable
# replicas, each with its own gain-set cache, behind one Service (connection balancing by kube-proxy), and
# a headless Service that lists them for the proxy (deploy/k8s/dsas-proxy.yaml, routing by key). See
# deploy/README.md ("Beyond one machine") for how the replicas share the work and what a lost replica
# costs.
#
#   kubectl apply -f deploy/k8s/dsas-server.yaml
#
# The image is the `server` target of deploy/Dockerfile, pushed to a registry the cluster pulls from.
apiVersion: apps/v1
kind: Deployment
metadata:
  name: dsas-server
  labels:
    app.kubernetes.io/name: dsas-server
spec:
  replicas: 2
  selector:
    matchLabels:
      app.kubernetes.io/name: dsas-server
  strategy:
    type: RollingUpdate
    rollingUpdate:
      maxUnavailable: 0
      maxSurge: 1
  template:
    metadata:
      labels:
        app.kubernetes.io/name: dsas-server
      annotations:
        prometheus.io/scrape: "true"
        prometheus.io/port: "9464"
        prometheus.io/path: /metrics
    spec:
      # SIGTERM: NOT_SERVING at once (readiness drops, the Service stops routing), open Step streams end
      # with UNAVAILABLE (clients reconnect elsewhere), in-flight RPCs get DSAS_SHUTDOWN_GRACE_SECS.
      terminationGracePeriodSeconds: 20
      automountServiceAccountToken: false
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        runAsGroup: 10001
        fsGroup: 10001
        seccompProfile:
          type: RuntimeDefault
      containers:
        - name: dsas-server
          image: dsas-server:latest
          imagePullPolicy: IfNotPresent
          ports:
            - name: grpc
              containerPort: 50051
            - name: metrics
              containerPort: 9464
          env:
            - name: DSAS_LISTEN
              value: 0.0.0.0:50051
            - name: DSAS_METRICS_LISTEN
              value: 0.0.0.0:9464
            - name: DSAS_STORE
              value: /var/lib/dsas/store
            # One synthesis per CPU of the limit below; more would only share the same cores.
            - name: DSAS_MAX_CONCURRENT_SYNTHESES
              value: "2"
            - name: DSAS_SHUTDOWN_GRACE_SECS
              value: "10"
            # Peer fill: a miss is fetched from the other pods (every address of the headless Service,
            # resolved on each miss; this pod's own skipped) before it is synthesised, and each synthesis
            # is copied to one other pod (DSAS_PEER_COPIES, default 1).
            - name: POD_IP
              valueFrom:
                fieldRef:
                  fieldPath: status.podIP
            - name: POD_NAMESPACE
              valueFrom:
                fieldRef:
                  fieldPath: metadata.namespace
            - name: DSAS_PEERS
              value: http://dsas-server-peers.$(POD_NAMESPACE).svc.cluster.local:50051
            - name: DSAS_PEER_SELF
              value: $(POD_IP):50051
          # A synthesis keeps its CPU busy for tens of seconds; the Step path is light.
          resources:
            requests:
              cpu: "1"
              memory: 256Mi
            limits:
              cpu: "2"
              memory: 1Gi
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            capabilities:
              drop: ["ALL"]
          # grpc.health.v1: NOT_SERVING until the store is open and from the start of shutdown.
          startupProbe:
            grpc:
              port: 50051
            periodSeconds: 2
            failureThreshold: 30
          readinessProbe:
            grpc:
              port: 50051
              service: dsas.v1.SharedControl
            periodSeconds: 5
            timeoutSeconds: 3
            failureThreshold: 2
          # Generous: a replica busy with two syntheses must not be restarted for a slow answer.
          livenessProbe:
            grpc:
              port: 50051
            periodSeconds: 10
            timeoutSeconds: 5
            failureThreshold: 6
          volumeMounts:
            - name: store
              mountPath: /var/lib/dsas
      volumes:
        # The gain store is a cache of pure functions of their key: a replica that is replaced starts
        # empty and re-synthesises on demand. For a cache that survives rescheduling, run the same pod
        # template as a StatefulSet with a volumeClaimTemplate mounted here (sled locks its directory:
        # one volume per replica, never a shared one).
        - name: store
          emptyDir:
            sizeLimit: 1Gi
---
apiVersion: v1
kind: Service
metadata:
  name: dsas-server
  labels:
    app.kubernetes.io/name: dsas-server
spec:
  selector:
    app.kubernetes.io/name: dsas-server
  ports:
    - name: grpc
      port: 50051
      targetPort: grpc
      appProtocol: kubernetes.io/h2c
    - name: metrics
      port: 9464
      targetPort: metrics
---
# Headless: DNS answers this name with the address of every ready replica. The proxy
# (deploy/k8s/dsas-proxy.yaml) builds its ring from it, and the replicas are to find their peers by it
# (phase 2 of issue 12, deploy/README.md).
apiVersion: v1
kind: Service
metadata:
  name: dsas-server-peers
  labels:
    app.kubernetes.io/name: dsas-server
spec:
  clusterIP: None
  selector:
    app.kubernetes.io/name: dsas-server
  ports:
    - name: grpc
      port: 50051
      targetPort: grpc
      appProtocol: kubernetes.io/h2c
---
# Keep one replica up through voluntary disruptions (node drains, upgrades).
apiVersion: policy/v1
kind: PodDisruptionBudget
metadata:
  name: dsas-server
spec:
  minAvailable: 1
  selector:
    matchLabels:
      app.kubernetes.io/name: dsas-server
