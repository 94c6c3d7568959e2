# Voluntary disruptions (node drains, upgrades) take one pod at a time, so
# its streams resume on the others without exceeding their capacity.
apiVersion: policy/v1
kind: PodDisruptionBudget
metadata:
  name: gestyle-server
  labels:
    app.kubernetes.io/name: gestyle-server
spec:
  maxUnavailable: 1
  selector:
    matchLabels:
      app.kubernetes.io/name: gestyle-server
