# Where the seeker keeps its job table. PostgreSQL runs outside this
# deployment (a managed database or your own server); set db-url to it.
# The default names the trial database of postgres-trial.yaml. A URL that
# carries a password belongs in a Secret instead of this ConfigMap.
apiVersion: v1
kind: ConfigMap
metadata:
  name: seeker-config
  labels:
    app.kubernetes.io/part-of: seeker
data:
  db-url: postgres://seeker@seeker-postgres:5432/seeker
