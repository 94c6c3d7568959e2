# Headless: DNS returns every ready pod, and clients balance round_robin
# over them (gestyle-client --server dns:///gestyle-server.<ns>.svc:50051).
# A ClusterIP would pin each long-lived stream's connection to one pod.
apiVersion: v1
kind: Service
metadata:
  name: gestyle-server
  labels:
    app.kubernetes.io/name: gestyle-server
spec:
  clusterIP: None
  # Draining pods leave DNS at once (readiness), new pods join when ready.
  publishNotReadyAddresses: false
  selector:
    app.kubernetes.io/name: gestyle-server
  ports:
    - name: grpc
      port: 50051
      targetPort: grpc
      protocol: TCP
      appProtocol: grpc
    - name: metrics
      port: 9464
      targetPort: metrics
      protocol: TCP
