apiVersion: apps/v1
kind: Deployment
metadata:
  name: gestyle-server
  labels:
    app.kubernetes.io/name: gestyle-server
spec:
  replicas: 3
  revisionHistoryLimit: 5
  selector:
    matchLabels:
      app.kubernetes.io/name: gestyle-server
  strategy:
    type: RollingUpdate
    rollingUpdate:
      # A new pod is ready before an old one starts draining.
      maxSurge: 1
      maxUnavailable: 0
  template:
    metadata:
      labels:
        app.kubernetes.io/name: gestyle-server
      annotations:
        prometheus.io/scrape: "true"
        prometheus.io/port: "9464"
        prometheus.io/path: /metrics
    spec:
      # preStop sleep (5 s) + --drain-timeout (20 s) + the server's final
      # 1 s shutdown, with margin: SIGKILL never cuts a drain short.
      terminationGracePeriodSeconds: 40
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        runAsGroup: 10001
        fsGroup: 10001
        seccompProfile:
          type: RuntimeDefault
      topologySpreadConstraints:
        - maxSkew: 1
          topologyKey: kubernetes.io/hostname
          whenUnsatisfiable: ScheduleAnyway
          labelSelector:
            matchLabels:
              app.kubernetes.io/name: gestyle-server
      containers:
        - name: gestyle-server
          image: gestyle-server:0.1.0
          imagePullPolicy: IfNotPresent
          envFrom:
            - configMapRef:
                name: gestyle-server-config
          args:
            - --listen=$(GESTYLE_LISTEN)
            - --metrics-listen=$(GESTYLE_METRICS_LISTEN)
            - --health-listen=$(GESTYLE_HEALTH_LISTEN)
            - --model=$(GESTYLE_MODEL)
            - --realtime-model=$(GESTYLE_REALTIME_MODEL)
            - --styles-dir=$(GESTYLE_STYLES_DIR)
            - --bank-dir=$(GESTYLE_BANK_DIR)
            - --max-streams=$(GESTYLE_MAX_STREAMS)
            - --bank-cache-bytes=$(GESTYLE_BANK_CACHE_BYTES)
            - --idle-timeout=$(GESTYLE_IDLE_TIMEOUT)
            - --max-message-bytes=$(GESTYLE_MAX_MESSAGE_BYTES)
            - --max-style-bytes=$(GESTYLE_MAX_STYLE_BYTES)
            - --workers=$(GESTYLE_WORKERS)
            - --drain-timeout=$(GESTYLE_DRAIN_TIMEOUT)
            - --tls-cert=$(GESTYLE_TLS_CERT)
            - --tls-key=$(GESTYLE_TLS_KEY)
            - --tls-client-ca=$(GESTYLE_TLS_CLIENT_CA)
            - --auth-token-file=$(GESTYLE_AUTH_TOKEN_FILE)
          ports:
            - name: grpc
              containerPort: 50051
              protocol: TCP
            - name: metrics
              containerPort: 9464
              protocol: TCP
            - name: health
              containerPort: 8081
              protocol: TCP
          # Native gRPC probes (grpc.health.v1) on the plaintext health port.
          # The server reports NOT_SERVING from SIGTERM on: readiness drops
          # the pod from the Service's endpoints within ~2 s.
          startupProbe:
            grpc:
              port: 8081
            periodSeconds: 2
            failureThreshold: 60
          readinessProbe:
            grpc:
              port: 8081
            periodSeconds: 2
            failureThreshold: 1
          # Generous, so that a drain (NOT_SERVING for up to 20 s) never
          # looks like a dead process.
          livenessProbe:
            grpc:
              port: 8081
            periodSeconds: 10
            timeoutSeconds: 5
            failureThreshold: 6
          lifecycle:
            # Endpoint removal propagates to clients and proxies before the
            # SIGTERM that starts the drain.
            preStop:
              exec:
                command: ["/bin/sleep", "5"]
          resources:
            # deploy/README.md "Sizing": two model workers plus gRPC's
            # polling threads; memory for --max-streams streams at 253 KiB,
            # the bank cache (256 MiB) and, in the limit, uploads.
            requests:
              cpu: "2"
              memory: 640Mi
            limits:
              cpu: "2"
              memory: 896Mi
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            capabilities:
              drop: ["ALL"]
          volumeMounts:
            - name: banks
              mountPath: /var/lib/gestyle/banks
            - name: tls
              mountPath: /etc/gestyle/tls
              readOnly: true
      volumes:
        # Per-pod style banks; see bank-pvc.yaml for a shared volume.
        - name: banks
          emptyDir:
            sizeLimit: 1Gi
        - name: tls
          secret:
            secretName: gestyle-server-tls
            optional: true
