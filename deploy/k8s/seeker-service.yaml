# The coordinator's in-cluster address: workers dial seeker:50051 (gRPC);
# the viewer and the Prometheus /metrics endpoint answer on seeker:8080.
apiVersion: v1
kind: Service
metadata:
  name: seeker
  labels:
    app.kubernetes.io/name: seeker
    app.kubernetes.io/component: coordinator
    app.kubernetes.io/part-of: seeker
spec:
  type: ClusterIP
  selector:
    app.kubernetes.io/name: seeker
    app.kubernetes.io/component: coordinator
  ports:
    - name: grpc
      port: 50051
      targetPort: grpc
      appProtocol: grpc
    - name: http
      port: 8080
      targetPort: http
      appProtocol: http
