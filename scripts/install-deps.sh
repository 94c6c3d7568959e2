#!/usr/bin/env bash
# Installs every build, test and run dependency from Debian 12's archive.
# Idempotent: when everything is already installed it only checks and exits.
set -euo pipefail

PACKAGES=(
  build-essential cmake ninja-build pkg-config git
  clang libclang-rt-14-dev clang-format
  libeigen3-dev libabsl-dev
  libprotobuf-dev protobuf-compiler libgrpc++-dev protobuf-compiler-grpc
  libgtest-dev libgmock-dev libbenchmark-dev
  nlohmann-json3-dev prometheus-cpp-dev
  libcli11-dev  # command-line options of every binary (common/options)
  libtorch-dev
  python3 python3-grpcio python3-protobuf python3-yaml
  # the Python client package (client/python): pip install into a venv
  # made with --system-site-packages, stubs from protoc above
  python3-numpy python3-venv python3-pip python3-setuptools python3-wheel
  openssl libssl-dev
  chromium  # headless browser test of the viewer (tests/viewer)
)

missing=()
for p in "${PACKAGES[@]}"; do
  if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed"; then
    missing+=("$p")
  fi
done
if [ ${#missing[@]} -eq 0 ]; then
  echo "install-deps: all ${#PACKAGES[@]} packages present"
  exit 0
fi

SUDO=""
if [ "$(id -u)" -ne 0 ]; then SUDO="sudo"; fi
echo "install-deps: installing ${missing[*]}"
$SUDO apt-get update -qq
DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}"
