# Clients' streams pin to an Envoy pod (a ClusterIP is fine here); Envoy
# picks the gestyle-server pod per call by the style-id hash.
apiVersion: v1
kind: Service
metadata:
  name: gestyle-envoy
  labels:
    app.kubernetes.io/name: gestyle-envoy
spec:
  selector:
    app.kubernetes.io/name: gestyle-envoy
  ports:
    - name: grpc
      port: 50051
      targetPort: grpc
      protocol: TCP
      appProtocol: grpc
