# The coordinator: one replica, because it owns the run and hands out the
# job leases. Recreate (rather than a rolling update) keeps two coordinators
# from ever serving the same job table at once; workers reconnect by
# themselves while it restarts.
apiVersion: apps/v1
kind: Deployment
metadata:
  name: seeker
  labels:
    app.kubernetes.io/name: seeker
    app.kubernetes.io/component: coordinator
    app.kubernetes.io/part-of: seeker
spec:
  replicas: 1
  strategy:
    type: Recreate
  selector:
    matchLabels:
      app.kubernetes.io/name: seeker
      app.kubernetes.io/component: coordinator
  template:
    metadata:
      labels:
        app.kubernetes.io/name: seeker
        app.kubernetes.io/component: coordinator
        app.kubernetes.io/part-of: seeker
    spec:
      # The Service named `seeker` would otherwise inject SEEKER_PORT and
      # similar variables, which look like Seeker settings but are not.
      enableServiceLinks: false
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        runAsGroup: 10001
        fsGroup: 10001
        seccompProfile:
          type: RuntimeDefault
      terminationGracePeriodSeconds: 30
      containers:
        - name: seeker
          image: seeker:0.1.0
          imagePullPolicy: IfNotPresent
          # The image's entrypoint (tini) stays; these replace its command.
          args:
            - seeker
            - start
            - --space
            - /opt/seeker/examples/fmtv-space.toml
            - --db
            - $(SEEKER_DB_URL)
            - --listen
            - 0.0.0.0:50051
            - --http
            - 0.0.0.0:8080
            # The worker Deployment does the evaluation.
            - --local-workers
            - "0"
            - --token-file
            - /var/run/secrets/seeker/token
          env:
            # One JSON object per log line, for the cluster's log collector.
            - name: SEEKER_LOG_FORMAT
              value: json
            - name: SEEKER_DB_URL
              valueFrom:
                configMapKeyRef:
                  name: seeker-config
                  key: db-url
          ports:
            - name: grpc
              containerPort: 50051
            - name: http
              containerPort: 8080
          # `seeker health` calls grpc.health.v1 with service "", which the
          # seeker answers SERVING without a token: the same command as the
          # compose health check and the Slurm script. Unlike a native gRPC
          # probe it also speaks TLS (add --tls-ca and, under mutual TLS,
          # --tls-cert/--tls-key, with --addr localhost:50051).
          readinessProbe:
            exec:
              command: ["seeker", "health", "--addr", "127.0.0.1:50051", "--timeout", "2"]
            timeoutSeconds: 3
            periodSeconds: 5
            failureThreshold: 3
          livenessProbe:
            exec:
              command: ["seeker", "health", "--addr", "127.0.0.1:50051", "--timeout", "2"]
            timeoutSeconds: 3
            initialDelaySeconds: 15
            periodSeconds: 10
            failureThreshold: 6
          resources:
            requests:
              cpu: 250m
              memory: 256Mi
            limits:
              cpu: "1"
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
      # TLS (off here): create a Secret of PEM files, e.g.
      #   kubectl create secret generic seeker-tls --from-file=tls.crt=seeker.pem \
      #     --from-file=tls.key=seeker.key --from-file=ca.crt=ca.pem
      # (the certificate naming `seeker`, the Service, and `localhost` for the
      # probes), mount it like the token at /var/run/secrets/seeker-tls, add
      # `--tls-cert /var/run/secrets/seeker-tls/tls.crt --tls-key
      # /var/run/secrets/seeker-tls/tls.key` to the args (and
      # `--tls-client-ca /var/run/secrets/seeker-tls/ca.crt` for mutual TLS),
      # and `--tls-ca /var/run/secrets/seeker-tls/ca.crt` with `--addr
      # localhost:50051` to both probes. worker-deployment.yaml shows the
      # worker's side.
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
