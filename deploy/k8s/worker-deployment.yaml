# The workers. `replicas` is the knob: each replica is one worker process
# with as many evaluation threads as its CPU limit, so the cluster runs
# replicas x limits.cpu evaluations at once:
#   kubectl scale deployment/seeker-worker --replicas=16
#
# Horizontal Pod Autoscaler: workers are CPU-bound while jobs remain and
# idle once the run is done, so CPU utilisation is a fair signal.
# worker-hpa.yaml scales this Deployment between 1 and 32 replicas at 80%
# CPU. When the HPA is used, delete `replicas` below (or leave it at the
# HPA's minimum), or every `kubectl apply` resets the count the HPA chose.
# A scale-down sends SIGTERM: the worker finishes the job in hand within
# terminationGracePeriodSeconds, and any lease it still held expires and is
# handed out again, so no result is lost.
apiVersion: apps/v1
kind: Deployment
metadata:
  name: seeker-worker
  labels:
    app.kubernetes.io/name: seeker-worker
    app.kubernetes.io/component: worker
    app.kubernetes.io/part-of: seeker
spec:
  replicas: 4
  selector:
    matchLabels:
      app.kubernetes.io/name: seeker-worker
      app.kubernetes.io/component: worker
  template:
    metadata:
      labels:
        app.kubernetes.io/name: seeker-worker
        app.kubernetes.io/component: worker
        app.kubernetes.io/part-of: seeker
    spec:
      enableServiceLinks: false
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        runAsGroup: 10001
        fsGroup: 10001
        seccompProfile:
          type: RuntimeDefault
      # Time for a draining worker to finish and report its current job.
      terminationGracePeriodSeconds: 120
      containers:
        - name: worker
          image: seeker:0.1.0
          imagePullPolicy: IfNotPresent
          # A worker serves nothing, so it has no probe: it reconnects to
          # the seeker with backoff by itself, and exits non-zero (and is
          # restarted) only on an error it cannot recover from.
          args:
            - worker
            - --seeker
            - http://seeker:50051
            - --token-file
            - /var/run/secrets/seeker/token
            - --threads
            - $(WORKER_THREADS)
          env:
            # One JSON object per log line, for the cluster's log collector.
            - name: SEEKER_LOG_FORMAT
              value: json
            # One thread per CPU of the limit (rounded up).
            - name: WORKER_THREADS
              valueFrom:
                resourceFieldRef:
                  containerName: worker
                  resource: limits.cpu
                  divisor: "1"
          resources:
            requests:
              cpu: "2"
              memory: 512Mi
            limits:
              cpu: "2"
              memory: 1Gi
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            capabilities:
              drop: ["ALL"]
          volumeMounts:
            - name: token
              mountPath: /var/run/secrets/seeker
              readOnly: true
            - name: tmp
              mountPath: /tmp
      # TLS (off here): mount the CA of the `seeker-tls` Secret (see
      # seeker-deployment.yaml) at /var/run/secrets/seeker-tls and dial
      # `--seeker https://seeker:50051 --tls-ca
      # /var/run/secrets/seeker-tls/ca.crt`; under mutual TLS add
      # `--tls-cert`/`--tls-key` with a client certificate from another
      # Secret signed by the seeker's --tls-client-ca.
      volumes:
        - name: token
          secret:
            secretName: seeker-token
            items:
              - key: token
                path: token
            # 0440: readable by the owner and the pod's fsGroup only.
            defaultMode: 288
        - name: tmp
          emptyDir: {}
