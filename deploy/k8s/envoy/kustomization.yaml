# Optional front: Envoy hashing each call's x-gestyle-style-id header onto
# a ring of the gestyle-server pods (ring_hash), so that a style's streams
# meet the replica that already holds its bank, and only ~1/N of the styles
# move when a pod comes or goes. Clients then use the ClusterIP Service
# gestyle-envoy:50051 (gestyle-client and the Python client send the
# header on every Stylize call and on re-registrations).
#   kubectl apply -k deploy/k8s && kubectl apply -k deploy/k8s/envoy
apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization
resources:
  - configmap.yaml
  - deployment.yaml
  - service.yaml
