# Optional (Prometheus Operator): scrape every gestyle-server pod's
# /metrics through the headless Service's `metrics` port. Without the
# operator, the pod annotations prometheus.io/{scrape,port,path} serve the
# usual kubernetes_sd scrape config.
apiVersion: monitoring.coreos.com/v1
kind: ServiceMonitor
metadata:
  name: gestyle-server
  labels:
    app.kubernetes.io/name: gestyle-server
spec:
  selector:
    matchLabels:
      app.kubernetes.io/name: gestyle-server
  endpoints:
    - port: metrics
      path: /metrics
      interval: 15s
