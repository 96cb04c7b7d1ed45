# The nightly regression on Kubernetes: a Dask scheduler and two workers (the millsim image), and a
# CronJob running `millsim regress` against them. Reports stay on the millsim-reports volume, one folder
# per night (reports/<date>/index.html, junit.xml, summary.json); the synthesis cache is shared by the
# workers so a controller is designed once. Push the image to your registry and change `image:` below
# (and in deploy/docker-compose.yml) to match.
#   kubectl apply -n millsim -f deploy/k8s/millsim-regress.yaml
apiVersion: v1
kind: PersistentVolumeClaim
metadata:
  name: millsim-reports
  labels: {app.kubernetes.io/name: millsim, app.kubernetes.io/component: regress}
spec:
  accessModes: [ReadWriteOnce]
  resources: {requests: {storage: 5Gi}}
---
apiVersion: v1
kind: PersistentVolumeClaim
metadata:
  name: millsim-synthesis-cache
  labels: {app.kubernetes.io/name: millsim, app.kubernetes.io/component: dask}
spec:
  accessModes: [ReadWriteMany]
  resources: {requests: {storage: 1Gi}}
---
apiVersion: v1
kind: Service
metadata:
  name: dask-scheduler
  labels: {app.kubernetes.io/name: millsim, app.kubernetes.io/component: dask-scheduler}
spec:
  selector: {app.kubernetes.io/name: millsim, app.kubernetes.io/component: dask-scheduler}
  ports:
    - {name: dask, port: 8786, targetPort: 8786}
---
apiVersion: apps/v1
kind: Deployment
metadata:
  name: dask-scheduler
  labels: {app.kubernetes.io/name: millsim, app.kubernetes.io/component: dask-scheduler}
spec:
  replicas: 1
  selector:
    matchLabels: {app.kubernetes.io/name: millsim, app.kubernetes.io/component: dask-scheduler}
  template:
    metadata:
      labels: {app.kubernetes.io/name: millsim, app.kubernetes.io/component: dask-scheduler}
    spec:
      securityContext: {runAsNonRoot: true, runAsUser: 10001, runAsGroup: 65534}
      containers:
        - name: scheduler
          image: millsim:0.1.0
          command: ["dask", "scheduler", "--host", "0.0.0.0", "--port", "8786", "--no-dashboard"]
          ports: [{containerPort: 8786, name: dask}]
          securityContext: {allowPrivilegeEscalation: false, readOnlyRootFilesystem: true, capabilities: {drop: [ALL]}}
          resources: {requests: {cpu: 100m, memory: 256Mi}, limits: {memory: 1Gi}}
          volumeMounts: [{name: tmp, mountPath: /tmp}]
      volumes: [{name: tmp, emptyDir: {}}]
---
apiVersion: apps/v1
kind: Deployment
metadata:
  name: dask-worker
  labels: {app.kubernetes.io/name: millsim, app.kubernetes.io/component: dask-worker}
spec:
  replicas: 2
  selector:
    matchLabels: {app.kubernetes.io/name: millsim, app.kubernetes.io/component: dask-worker}
  template:
    metadata:
      labels: {app.kubernetes.io/name: millsim, app.kubernetes.io/component: dask-worker}
    spec:
      securityContext: {runAsNonRoot: true, runAsUser: 10001, runAsGroup: 65534, fsGroup: 65534}
      containers:
        - name: worker
          image: millsim:0.1.0
          command: ["dask", "worker", "tcp://dask-scheduler:8786", "--nworkers", "1", "--nthreads", "1",
                    "--no-dashboard"]
          env:
            - {name: MILLSIM_CACHE_DIR, value: /var/cache/millsim}
            - {name: NUMBA_CACHE_DIR, value: /tmp/numba}
            - {name: MPLCONFIGDIR, value: /tmp/matplotlib}
          securityContext: {allowPrivilegeEscalation: false, readOnlyRootFilesystem: true, capabilities: {drop: [ALL]}}
          resources: {requests: {cpu: "1", memory: 1Gi}, limits: {memory: 2Gi}}
          volumeMounts:
            - {name: synthesis-cache, mountPath: /var/cache/millsim}
            - {name: tmp, mountPath: /tmp}
      volumes:
        - {name: synthesis-cache, persistentVolumeClaim: {claimName: millsim-synthesis-cache}}
        - {name: tmp, emptyDir: {}}
---
apiVersion: batch/v1
kind: CronJob
metadata:
  name: millsim-regress
  labels: {app.kubernetes.io/name: millsim, app.kubernetes.io/component: regress}
spec:
  schedule: "0 2 * * *"
  timeZone: Etc/UTC
  concurrencyPolicy: Forbid
  startingDeadlineSeconds: 3600
  successfulJobsHistoryLimit: 7
  failedJobsHistoryLimit: 14
  jobTemplate:
    spec:
      backoffLimit: 0  # a regression is a result, not a transient error: never rerun it
      activeDeadlineSeconds: 1800
      template:
        metadata:
          labels: {app.kubernetes.io/name: millsim, app.kubernetes.io/component: regress}
        spec:
          restartPolicy: Never
          # SIGTERM first, SIGKILL after this: millsim stops its worker processes and closes its files within
          # services.runtime.SHUTDOWN_BUDGET_S (20 s)
          terminationGracePeriodSeconds: 60
          securityContext: {runAsNonRoot: true, runAsUser: 10001, runAsGroup: 65534, fsGroup: 65534}
          containers:
            - name: regress
              image: millsim:0.1.0
              command: ["millsim", "regress", "--dask", "tcp://dask-scheduler:8786",
                        "--report", "/var/lib/millsim/reports/{date}"]
              env:
                - {name: MILLSIM_CACHE_DIR, value: /tmp/millsim-cache}
                - {name: NUMBA_CACHE_DIR, value: /tmp/numba}
                - {name: MPLCONFIGDIR, value: /tmp/matplotlib}
              securityContext: {allowPrivilegeEscalation: false, readOnlyRootFilesystem: true, capabilities: {drop: [ALL]}}
              resources: {requests: {cpu: 200m, memory: 512Mi}, limits: {memory: 1Gi}}
              volumeMounts:
                - {name: reports, mountPath: /var/lib/millsim/reports}
                - {name: tmp, mountPath: /tmp}
          volumes:
            - {name: reports, persistentVolumeClaim: {claimName: millsim-reports}}
            - {name: tmp, emptyDir: {}}
