# The gnPN allocation service: stateless replicas of the image built from the repository's
# Dockerfile (`make docker-image`; push it and set the name in kustomization.yaml).
apiVersion: apps/v1
kind: Deployment
metadata:
  name: gnpn
  labels:
    app.kubernetes.io/name: gnpn
    app.kubernetes.io/component: api
spec:
  replicas: 2
  revisionHistoryLimit: 5
  selector:
    matchLabels:
      app.kubernetes.io/name: gnpn
      app.kubernetes.io/component: api
  strategy:
    type: RollingUpdate
    rollingUpdate:
      maxUnavailable: 0
      maxSurge: 1
  template:
    metadata:
      labels:
        app.kubernetes.io/name: gnpn
        app.kubernetes.io/component: api
      annotations:
        # For a Prometheus that discovers pods by annotation; /metrics needs no API key.
        prometheus.io/scrape: "true"
        prometheus.io/port: "8000"
        prometheus.io/path: /metrics
    spec:
      # A Service named gnpn would otherwise inject GNPN_PORT, GNPN_SERVICE_HOST, ... into the
      # environment, which the service reads as (unknown) GNPN_* settings.
      enableServiceLinks: false
      automountServiceAccountToken: false
      # Longer than the slowest request: GNPN_MAX_TIME_LIMIT_MS (30 s) within --graceful-timeout
      # (50 s), after the 5 s preStop pause.
      terminationGracePeriodSeconds: 60
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        runAsGroup: 10001
        fsGroup: 10001
        seccompProfile:
          type: RuntimeDefault
      affinity:
        podAntiAffinity:
          preferredDuringSchedulingIgnoredDuringExecution:
            - weight: 100
              podAffinityTerm:
                topologyKey: kubernetes.io/hostname
                labelSelector:
                  matchLabels:
                    app.kubernetes.io/name: gnpn
                    app.kubernetes.io/component: api
      containers:
        - name: gnpn
          image: gnpn:latest
          imagePullPolicy: IfNotPresent
          # One process per pod (scale with replicas); on SIGTERM in-flight requests finish
          # within 50 s, then the process exits 0.
          command: ["gnpn", "serve", "--host", "0.0.0.0", "--port", "8000",
                    "--graceful-timeout", "50"]
          ports:
            - name: http
              containerPort: 8000
              protocol: TCP
          env:
            # One solve per CPU of the limit (resourceFieldRef rounds up to whole CPUs).
            - name: GNPN_SOLVE_CONCURRENCY
              valueFrom:
                resourceFieldRef:
                  containerName: gnpn
                  resource: limits.cpu
                  divisor: "1"
            - name: GNPN_TORCH_THREADS
              value: "1"
            - name: GNPN_MAX_TIME_LIMIT_MS
              value: "30000"
            # Jobs (POST /jobs) in a per-pod SQLite file on the /tmp emptyDir: lost with the
            # pod and not shared between replicas. deploy/kubernetes/postgres shares them.
            - name: GNPN_DATA_DIR
              value: /tmp/gnpn
            # With an API key (create the Secret first, docs/deploy.md "Kubernetes"):
            # - name: GNPN_API_KEY
            #   valueFrom:
            #     secretKeyRef: {name: gnpn-api-key, key: api-key}
          resources:
            # Measured with `python3 deploy/docker/check_image.py --measure-memory` (docker
            # stats and the cgroup's peak; server + 2 LKH worker processes; 2 CPUs): 214 MiB
            # idle, 404 MiB peak after 2 concurrent 2000-task requests, 763-896 MiB peak with 2
            # concurrent 5000-task requests (GNPN_MAX_TASKS' default, the largest allowed).
            # 1.5 GiB leaves room for the LKH workers' slow growth. requests = limits:
            # Guaranteed QoS, and GNPN_SOLVE_CONCURRENCY = the CPU limit.
            requests:
              cpu: "2"
              memory: 1536Mi
            limits:
              cpu: "2"
              memory: 1536Mi
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            runAsNonRoot: true
            runAsUser: 10001
            runAsGroup: 10001
            capabilities:
              drop: ["ALL"]
          volumeMounts:
            # The only writable path: temporary files and, with --workers > 1,
            # PROMETHEUS_MULTIPROC_DIR (a fresh directory under /tmp).
            - name: tmp
              mountPath: /tmp
          # The model loads in seconds; allow a minute on a slow node before liveness counts.
          startupProbe:
            httpGet:
              path: /healthz
              port: http
            periodSeconds: 2
            timeoutSeconds: 5
            failureThreshold: 30
          livenessProbe:
            httpGet:
              path: /healthz
              port: http
            periodSeconds: 10
            timeoutSeconds: 5
            failureThreshold: 3
          # /readyz runs a tiny allocation through the policy and LKH (cached for 10 s).
          readinessProbe:
            httpGet:
              path: /readyz
              port: http
            periodSeconds: 5
            timeoutSeconds: 5
            failureThreshold: 2
          lifecycle:
            # Let the endpoint removal reach every proxy before SIGTERM stops new requests.
            preStop:
              exec:
                command: ["sleep", "5"]
      volumes:
        - name: tmp
          emptyDir:
            sizeLimit: 64Mi
