# A fleet of eight simulators, each running the paper's three scenarios through the proxy
# (deploy/k8s/dsas-proxy.yaml; http://dsas-server:50051 reaches the replicas without it); each pod prints
# its summaries as JSON, so `kubectl logs job/dsas-sim` collects them.
#
#   kubectl apply -f deploy/k8s/dsas-sim-job.yaml
#
# The image is the `client` target of deploy/Dockerfile.
apiVersion: batch/v1
kind: Job
metadata:
  name: dsas-sim
  labels:
    app.kubernetes.io/name: dsas-sim
spec:
  completions: 8
  parallelism: 8
  backoffLimit: 2
  activeDeadlineSeconds: 1800
  template:
    metadata:
      labels:
        app.kubernetes.io/name: dsas-sim
    spec:
      restartPolicy: Never
      automountServiceAccountToken: false
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        runAsGroup: 10001
        fsGroup: 10001
        seccompProfile:
          type: RuntimeDefault
      containers:
        - name: dsas
          image: dsas-client:latest
          imagePullPolicy: IfNotPresent
          args: ["run", "paper", "--server", "http://dsas-proxy:50051", "--out", "/out", "--quiet", "--json"]
          resources:
            requests:
              cpu: 250m
              memory: 128Mi
            limits:
              cpu: "1"
              memory: 512Mi
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            capabilities:
              drop: ["ALL"]
          volumeMounts:
            - name: out
              mountPath: /out
      volumes:
        - name: out
          emptyDir:
            sizeLimit: 2Gi
