#!/usr/bin/env bash
# The README's main command: installs dependencies, builds, and runs the main
# job on the bundled clips, writing results under out/.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/install-deps.sh
cmake -S . -B build -G Ninja -DCMAKE_BUILD_TYPE=Release >/dev/null
cmake --build build -j "$(nproc)" --target gestyle
mkdir -p out
CLIP=data/bandai-namco-1/content/dataset-1_bye_normal_001.bvh
build/cli/gestyle inspect "$CLIP"
build/cli/gestyle convert "$CLIP" --fps 60 -o out/bye_normal_60fps.bvh
echo "results are in $(pwd)/out/"
