# The default Seeker deployment: the coordinator with its Service, the
# workers and the database URL. The token Secret `seeker-token` is made
# beforehand with kubectl (see docs/operations.md), so no token lives in the
# repository. Optional extras, applied by hand when wanted:
#   postgres-trial.yaml  a one-replica PostgreSQL for trials
#   worker-hpa.yaml      a Horizontal Pod Autoscaler for the workers
apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization
resources:
  - seeker-config.yaml
  - seeker-deployment.yaml
  - seeker-service.yaml
  - worker-deployment.yaml
# Both Deployments run the image seeker:0.1.0 built from deploy/Dockerfile.
# To run the copy your registry holds, add an `images:` override, e.g.
#   kustomize edit set image seeker=registry.example.com/seeker:0.1.0
