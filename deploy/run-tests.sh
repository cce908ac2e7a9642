#!/usr/bin/env bash
# Installs the Debian packages, builds pelletdem and runs the whole test suite; prints each
# step's wall time at the end.
set -euo pipefail
cd "$(dirname "$0")/.."
t0=$SECONDS
bash deploy/install-deps.sh
t1=$SECONDS
cmake -S . -B build -G Ninja -DCMAKE_BUILD_TYPE=Release
cmake --build build -j "$(nproc)"
t2=$SECONDS
ctest --test-dir build --output-on-failure -j "$(nproc)" --timeout 900
t3=$SECONDS
echo "run-tests: install $((t1 - t0)) s, configure and build $((t2 - t1)) s, tests $((t3 - t2)) s"
