# Server flags (gestyle-server --help), one key each; deployment.yaml passes
# every key as its flag through $(VAR) in the container's args, so changing
# a value here and rolling the Deployment is the only edit a flag needs.
apiVersion: v1
kind: ConfigMap
metadata:
  name: gestyle-server-config
  labels:
    app.kubernetes.io/name: gestyle-server
data:
  GESTYLE_LISTEN: "0.0.0.0:50051"
  GESTYLE_METRICS_LISTEN: "0.0.0.0:9464"
  # Plaintext gRPC health only: what the kubelet's probes call, also when
  # TLS is on (probes cannot present client certificates).
  GESTYLE_HEALTH_LISTEN: "0.0.0.0:8081"
  GESTYLE_MODEL: "/opt/gestyle/models/default.safetensors"
  # Served beside it as StreamConfig.model "realtime" ("" for none).
  GESTYLE_REALTIME_MODEL: "/opt/gestyle/models/realtime.safetensors"
  GESTYLE_STYLES_DIR: "/opt/gestyle/styles"
  # Registered clips persist here. The default volume is per pod (emptyDir):
  # a replica lacking a style answers NOT_FOUND and clients register it
  # again. Mount bank-pvc.yaml's ReadWriteMany volume to share banks.
  GESTYLE_BANK_DIR: "/var/lib/gestyle/banks"
  # deploy/README.md "Sizing": the chunk-1 ceiling of a 2-core pod.
  GESTYLE_MAX_STREAMS: "1100"
  GESTYLE_BANK_CACHE_BYTES: "268435456"
  GESTYLE_IDLE_TIMEOUT: "60s"
  GESTYLE_MAX_MESSAGE_BYTES: "16777216"
  GESTYLE_MAX_STYLE_BYTES: "67108864"
  GESTYLE_WORKERS: "2"
  # Below terminationGracePeriodSeconds minus the preStop sleep.
  GESTYLE_DRAIN_TIMEOUT: "20s"
  # TLS and the bearer token are off while these are empty. To turn them
  # on, create the Secret gestyle-server-tls (tls.crt, tls.key, optionally
  # ca.crt for mTLS and token) and set the paths under /etc/gestyle/tls.
  GESTYLE_TLS_CERT: ""
  GESTYLE_TLS_KEY: ""
  GESTYLE_TLS_CLIENT_CA: ""
  GESTYLE_AUTH_TOKEN_FILE: ""
