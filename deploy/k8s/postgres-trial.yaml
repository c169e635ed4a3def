# Optional, for trials only: a one-replica PostgreSQL 16 with a persistent
# volume, reachable only from the seeker's pods. Not in the default
# kustomization; apply it with `kubectl apply -f` and keep the default
# db-url of seeker-config.yaml. For real runs use a managed or
# properly administered PostgreSQL and point db-url at it.
apiVersion: v1
kind: Service
metadata:
  name: seeker-postgres
  labels:
    app.kubernetes.io/name: seeker-postgres
    app.kubernetes.io/part-of: seeker
spec:
  selector:
    app.kubernetes.io/name: seeker-postgres
  ports:
    - name: postgres
      port: 5432
      targetPort: postgres
---
apiVersion: apps/v1
kind: StatefulSet
metadata:
  name: seeker-postgres
  labels:
    app.kubernetes.io/name: seeker-postgres
    app.kubernetes.io/part-of: seeker
spec:
  serviceName: seeker-postgres
  replicas: 1
  selector:
    matchLabels:
      app.kubernetes.io/name: seeker-postgres
  template:
    metadata:
      labels:
        app.kubernetes.io/name: seeker-postgres
        app.kubernetes.io/part-of: seeker
    spec:
      containers:
        - name: postgres
          image: postgres:16
          env:
            - name: POSTGRES_USER
              value: seeker
            - name: POSTGRES_DB
              value: seeker
            # Trust, with the NetworkPolicy below letting only the seeker's
            # pods connect: adequate for a trial, not for production.
            - name: POSTGRES_HOST_AUTH_METHOD
              value: trust
            # A subfolder, because a fresh volume's root holds lost+found.
            - name: PGDATA
              value: /var/lib/postgresql/data/pgdata
          ports:
            - name: postgres
              containerPort: 5432
          readinessProbe:
            exec:
              command: ["pg_isready", "-U", "seeker", "-d", "seeker"]
            periodSeconds: 5
          livenessProbe:
            exec:
              command: ["pg_isready", "-U", "seeker", "-d", "seeker"]
            initialDelaySeconds: 30
            periodSeconds: 10
          resources:
            requests:
              cpu: 250m
              memory: 256Mi
            limits:
              cpu: "2"
              memory: 2Gi
          volumeMounts:
            - name: data
              mountPath: /var/lib/postgresql/data
  volumeClaimTemplates:
    - metadata:
        name: data
      spec:
        accessModes: ["ReadWriteOnce"]
        resources:
          requests:
            storage: 10Gi
---
apiVersion: networking.k8s.io/v1
kind: NetworkPolicy
metadata:
  name: seeker-postgres
  labels:
    app.kubernetes.io/name: seeker-postgres
    app.kubernetes.io/part-of: seeker
spec:
  podSelector:
    matchLabels:
      app.kubernetes.io/name: seeker-postgres
  policyTypes: ["Ingress"]
  ingress:
    - from:
        - podSelector:
            matchLabels:
              app.kubernetes.io/name: seeker
              app.kubernetes.io/component: coordinator
      ports:
        - port: 5432
