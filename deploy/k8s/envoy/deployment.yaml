apiVersion: apps/v1
kind: Deployment
metadata:
  name: gestyle-envoy
  labels:
    app.kubernetes.io/name: gestyle-envoy
spec:
  replicas: 2
  selector:
    matchLabels:
      app.kubernetes.io/name: gestyle-envoy
  template:
    metadata:
      labels:
        app.kubernetes.io/name: gestyle-envoy
    spec:
      terminationGracePeriodSeconds: 40
      securityContext:
        runAsNonRoot: true
        runAsUser: 101
        runAsGroup: 101
        seccompProfile:
          type: RuntimeDefault
      containers:
        - name: envoy
          image: envoyproxy/envoy:v1.29.2
          args: ["-c", "/etc/envoy/envoy.yaml", "--log-level", "warn",
                 "--disable-hot-restart"]
          ports:
            - name: grpc
              containerPort: 50051
              protocol: TCP
          readinessProbe:
            tcpSocket:
              port: grpc
            periodSeconds: 5
          livenessProbe:
            tcpSocket:
              port: grpc
            periodSeconds: 10
            failureThreshold: 3
          resources:
            requests:
              cpu: 500m
              memory: 128Mi
            limits:
              cpu: "1"
              memory: 256Mi
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            capabilities:
              drop: ["ALL"]
          volumeMounts:
            - name: config
              mountPath: /etc/envoy
              readOnly: true
      volumes:
        - name: config
          configMap:
            name: gestyle-envoy-config
