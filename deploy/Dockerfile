# syntax=docker/dockerfile:1
#
# gestyle-server image: Debian 12 build stage running the repository's own
# dependency script and the release build of scripts/test.sh, then a slim
# runtime with only the shared libraries the server links, the server, the
# default model and the bundled styles, run as a non-root user.
#
#   docker build -f deploy/Dockerfile -t gestyle-server:0.1.0 .
#
# The build context is the repository root (see .dockerignore). The binary
# is built for x86-64-v3 (AVX2 + FMA) like every build of the project;
# pass --build-arg GESTYLE_ARCH_FLAGS=-march=x86-64 for older hosts.
# tests/deploy/deploy_test.cc checks that every path, script and flag named
# here exists and that the runtime packages cover every library the server
# links.

FROM debian:12 AS build
ARG GESTYLE_ARCH_FLAGS=-march=x86-64-v3
WORKDIR /src
# The dependency layer depends on the script only, so source edits reuse it.
COPY scripts/install-deps.sh scripts/install-deps.sh
RUN bash scripts/install-deps.sh && rm -rf /var/lib/apt/lists/*
COPY . .
# scripts/test.sh's release configure (same generator, build type and
# -Werror); only the server is built.
RUN cmake -S . -B build -G Ninja -DCMAKE_BUILD_TYPE=Release -DGESTYLE_WERROR=ON \
      "-DGESTYLE_ARCH_FLAGS=${GESTYLE_ARCH_FLAGS}" \
 && cmake --build build -j "$(nproc)" --target gestyle-server \
 && strip build/server/gestyle-server

FROM debian:12-slim AS runtime
# Runtime halves of the -dev packages the server links: gRPC (with
# reflection, health checking), protobuf, Abseil, prometheus-cpp (metrics).
RUN apt-get update \
 && DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends \
      libgrpc++1.51 libgrpc29 libprotobuf32 libabsl20220623 \
      libprometheus-cpp-core1.0 libprometheus-cpp-pull1.0 ca-certificates \
 && rm -rf /var/lib/apt/lists/*
RUN groupadd --system --gid 10001 gestyle \
 && useradd --system --uid 10001 --gid gestyle --home-dir /var/lib/gestyle \
      --no-create-home --shell /usr/sbin/nologin gestyle \
 && mkdir -p /var/lib/gestyle/banks \
 && chown -R gestyle:gestyle /var/lib/gestyle
COPY --from=build /src/build/server/gestyle-server /usr/local/bin/gestyle-server
COPY models/default.safetensors /opt/gestyle/models/default.safetensors
# The real-time model, served beside it (StreamConfig.model "realtime").
COPY models/realtime.safetensors /opt/gestyle/models/realtime.safetensors
COPY data/bandai-namco-1/styles/ /opt/gestyle/styles/
# The bundled clips are CC BY-NC 4.0 (Bandai Namco Research Motion Dataset).
COPY data/bandai-namco-1/LICENSE /opt/gestyle/LICENSE.data
COPY data/README.md /opt/gestyle/README.data.md
# Fails the image build when a shared library is missing.
RUN ! ldd /usr/local/bin/gestyle-server | grep "not found" \
 && /usr/local/bin/gestyle-server --version >/dev/null

USER 10001:10001
WORKDIR /var/lib/gestyle
# gRPC, Prometheus /metrics, plaintext gRPC health (probes, also with TLS).
EXPOSE 50051 9464 8081
ENTRYPOINT ["/usr/local/bin/gestyle-server"]
CMD ["--listen=0.0.0.0:50051", \
     "--model=/opt/gestyle/models/default.safetensors", \
     "--realtime-model=/opt/gestyle/models/realtime.safetensors", \
     "--styles-dir=/opt/gestyle/styles", \
     "--bank-dir=/var/lib/gestyle/banks", \
     "--metrics-listen=0.0.0.0:9464", \
     "--health-listen=0.0.0.0:8081"]
