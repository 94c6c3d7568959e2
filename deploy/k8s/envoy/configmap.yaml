apiVersion: v1
kind: ConfigMap
metadata:
  name: gestyle-envoy-config
  labels:
    app.kubernetes.io/name: gestyle-envoy
data:
  envoy.yaml: |
    static_resources:
      listeners:
        - name: grpc
          address:
            socket_address: {address: 0.0.0.0, port_value: 50051}
          filter_chains:
            - filters:
                - name: envoy.filters.network.http_connection_manager
                  typed_config:
                    "@type": type.googleapis.com/envoy.extensions.filters.network.http_connection_manager.v3.HttpConnectionManager
                    stat_prefix: gestyle
                    codec_type: AUTO
                    # Streams run for hours; the server ends idle ones
                    # itself (--idle-timeout).
                    stream_idle_timeout: 300s
                    route_config:
                      name: gestyle
                      virtual_hosts:
                        - name: gestyle
                          domains: ["*"]
                          routes:
                            - match: {prefix: "/gestyle.v1.GestyleService/"}
                              route:
                                cluster: gestyle-server
                                timeout: 0s
                                hash_policy:
                                  - header: {header_name: x-gestyle-style-id}
                    http_filters:
                      - name: envoy.filters.http.router
                        typed_config:
                          "@type": type.googleapis.com/envoy.extensions.filters.http.router.v3.Router
      clusters:
        - name: gestyle-server
          # The headless Service resolves to every ready pod.
          type: STRICT_DNS
          dns_lookup_family: V4_ONLY
          dns_refresh_rate: 5s
          lb_policy: RING_HASH
          ring_hash_lb_config: {minimum_ring_size: 1024}
          typed_extension_protocol_options:
            envoy.extensions.upstreams.http.v3.HttpProtocolOptions:
              "@type": type.googleapis.com/envoy.extensions.upstreams.http.v3.HttpProtocolOptions
              explicit_http_config:
                http2_protocol_options: {}
          load_assignment:
            cluster_name: gestyle-server
            endpoints:
              - lb_endpoints:
                  - endpoint:
                      address:
                        socket_address: {address: gestyle-server, port_value: 50051}
                      # The plaintext health port (--health-listen).
                      health_check_config: {port_value: 8081}
          # Draining pods report NOT_SERVING: no new streams hash to them.
          health_checks:
            - timeout: 1s
              interval: 2s
              unhealthy_threshold: 1
              healthy_threshold: 1
              grpc_health_check: {}
    admin:
      address:
        socket_address: {address: 127.0.0.1, port_value: 9901}
