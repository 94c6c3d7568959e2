# Helm values for prometheus-community/prometheus-adapter, serving the
# gauge gestyle_active_streams as the per-pod custom metric the HPA
# (hpa.yaml) scales on:
#   helm install prometheus-adapter prometheus-community/prometheus-adapter \
#     -n monitoring -f deploy/k8s/monitoring/prometheus-adapter-values.yaml
# Check: kubectl get --raw \
#   "/apis/custom.metrics.k8s.io/v1beta1/namespaces/default/pods/*/gestyle_active_streams"
prometheus:
  url: http://prometheus-operated.monitoring.svc
  port: 9090
rules:
  default: false
  custom:
    - seriesQuery: 'gestyle_active_streams{namespace!="",pod!=""}'
      resources:
        overrides:
          namespace: {resource: "namespace"}
          pod: {resource: "pod"}
      name:
        matches: "^gestyle_active_streams$"
        as: "gestyle_active_streams"
      metricsQuery: 'sum(<<.Series>>{<<.LabelMatchers>>}) by (<<.GroupBy>>)'
