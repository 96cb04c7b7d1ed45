# The live mill on Kubernetes: `millsim serve` (REST and console on 8000, Zenoh peer on 7447) with its probes:
# liveness GET /health (the process answers), readiness GET /ready (the first coil is designed and the mill
# rolls; 503 before and after). The first start compiles the kernels and synthesises six controllers, so the
# startup probe allows five minutes. Regression reports written by the nightly CronJob (millsim-regress.yaml)
# are read from the same millsim-reports volume for GET /reports/latest. Set MILLSIM_API_TOKEN from a secret.
#   kubectl apply -n millsim -f deploy/k8s/millsim-serve.yaml
apiVersion: v1
kind: PersistentVolumeClaim
metadata:
  name: millsim-archives
  labels: {app.kubernetes.io/name: millsim, app.kubernetes.io/component: serve}
spec:
  accessModes: [ReadWriteOnce]
  resources: {requests: {storage: 20Gi}}  # the live archives prune themselves at MILLSIM_LIVE_ARCHIVE_KEEP_MB
---
apiVersion: v1
kind: Service
metadata:
  name: millsim
  labels: {app.kubernetes.io/name: millsim, app.kubernetes.io/component: serve}
spec:
  selector: {app.kubernetes.io/name: millsim, app.kubernetes.io/component: serve}
  ports:
    - {name: http, port: 8000, targetPort: 8000}
    - {name: zenoh, port: 7447, targetPort: 7447}
---
apiVersion: apps/v1
kind: Deployment
metadata:
  name: millsim
  labels: {app.kubernetes.io/name: millsim, app.kubernetes.io/component: serve}
spec:
  replicas: 1  # one live mill: it owns its archives and its Zenoh keys
  strategy: {type: Recreate}
  selector:
    matchLabels: {app.kubernetes.io/name: millsim, app.kubernetes.io/component: serve}
  template:
    metadata:
      labels: {app.kubernetes.io/name: millsim, app.kubernetes.io/component: serve}
    spec:
      securityContext: {runAsNonRoot: true, runAsUser: 10001, runAsGroup: 65534}
      terminationGracePeriodSeconds: 60  # SIGTERM, then this long to finish the archives before SIGKILL
      containers:
        - name: millsim
          image: millsim:0.1.0
          command: ["millsim", "serve", "--host", "0.0.0.0", "--port", "8000", "--zenoh-listen", "tcp/0.0.0.0:7447",
                    "--archive-dir", "/var/lib/millsim/archives", "--reports-dir", "/var/lib/millsim/reports"]
          env:
            - {name: MILLSIM_CACHE_DIR, value: /var/cache/millsim}
            - {name: NUMBA_CACHE_DIR, value: /var/cache/millsim/numba}
            - name: MILLSIM_API_TOKEN
              valueFrom: {secretKeyRef: {name: millsim-api-token, key: token, optional: true}}
          ports:
            - {name: http, containerPort: 8000}
            - {name: zenoh, containerPort: 7447}
          startupProbe:
            httpGet: {path: /health, port: http}
            periodSeconds: 10
            failureThreshold: 30
          livenessProbe:
            httpGet: {path: /health, port: http}
            periodSeconds: 20
            timeoutSeconds: 5
          readinessProbe:
            httpGet: {path: /ready, port: http}
            periodSeconds: 5
            timeoutSeconds: 5
          resources:
            requests: {cpu: "2", memory: 2Gi}  # the pacing thread wants a core of its own
          volumeMounts:
            - {name: archives, mountPath: /var/lib/millsim/archives}
            - {name: reports, mountPath: /var/lib/millsim/reports, readOnly: true}
            - {name: synthesis-cache, mountPath: /var/cache/millsim}
      volumes:
        - name: archives
          persistentVolumeClaim: {claimName: millsim-archives}
        - name: reports
          persistentVolumeClaim: {claimName: millsim-reports}
        - name: synthesis-cache
          persistentVolumeClaim: {claimName: millsim-synthesis-cache}
