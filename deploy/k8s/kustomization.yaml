# kubectl apply -k deploy/k8s
#
# gestyle-server behind a headless Service (clients balance round_robin over
# the pods themselves: a long-lived HTTP/2 stream would pin to one pod behind
# a ClusterIP), with an HPA on active streams and a PodDisruptionBudget.
# Optional extras, not listed here: monitoring/ (Prometheus adapter rules
# the HPA's custom metric needs), envoy/ (ring_hash front for bank
# locality), bank-pvc.yaml (a shared --bank-dir volume).
apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization
labels:
  - pairs:
      app.kubernetes.io/part-of: gestyle
    includeSelectors: false
resources:
  - configmap.yaml
  - deployment.yaml
  - service.yaml
  - hpa.yaml
  - pdb.yaml
images:
  # Built from deploy/Dockerfile; push it to your registry and set newName.
  - name: gestyle-server
    newTag: 0.1.0
