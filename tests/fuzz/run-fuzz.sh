#!/usr/bin/env bash
# Builds tests/fuzz/scenario_fuzz.cpp with clang's libFuzzer (ASan + UBSan) against a finished
# build's libraries and fuzzes the scenario JSON parsing and validation for a bounded time.
#   tests/fuzz/run-fuzz.sh BUILD_DIR [SECONDS=30]
# The instrumented code is the server boundary (server/api/scenario_api.cpp, compiled here);
# the proto, store and solver libraries come from BUILD_DIR (g++, same libstdc++). Starts from
# tests/fuzz/corpus/ and a dictionary of the scenario's JSON field names generated from the
# proto; a crash, sanitizer report, uncaught exception or a ValidationError without a field
# path fails (the reproducer is kept in BUILD_DIR/fuzz/).
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
root="$(cd "$here/../.." && pwd)"
build="$(cd "${1:?usage: run-fuzz.sh BUILD_DIR [SECONDS]}" && pwd)"
seconds="${2:-30}"
out="$build/fuzz"
mkdir -p "$out/corpus"
CXX="${FUZZ_CXX:-clang++}"
hdf5_libs="$(pkg-config --libs hdf5 2>/dev/null || echo "-L/usr/lib/x86_64-linux-gnu/hdf5/serial -lhdf5")"
flags=(-std=c++20 -g -O1 -fsanitize=fuzzer,address,undefined -fno-sanitize-recover=undefined
       -I"$root" -I"$build/proto/gen" -I/usr/include/eigen3 -DSPDLOG_FMT_EXTERNAL)
"$CXX" "${flags[@]}" -o "$out/scenario_fuzz" "$here/scenario_fuzz.cpp" "$root/server/api/scenario_api.cpp" \
  "$build/server/store/libpelletdem_store.a" "$build/solver/libpelletdem_solver.a" \
  "$build/proto/libpelletdem_proto.a" $hdf5_libs -lprotobuf -lspdlog -lfmt -lgomp -lpthread
# dictionary: every field of the scenario schema in its JSON (lowerCamel) spelling, and a few tokens
python3 - "$root/proto/pelletdem/v1/scenario.proto" > "$out/scenario.dict" <<'PY'
import re, sys
names = set()
for line in open(sys.argv[1]):
    m = re.match(r"\s*(?:optional\s+|repeated\s+)?[A-Za-z0-9_.]+\s+([a-z0-9_]+)\s*=\s*\d+\s*;", line)
    if m:
        parts = m.group(1).split("_")
        names.add(parts[0] + "".join(p.title() for p in parts[1:]))
for n in sorted(names):
    print('"\\"%s\\""' % n)
for t in ["{", "}", "[", "]", ":", ",", "null", "true", "false", "1e308", "-0", "\"NaN\"", "\"Infinity\"",
          "\"quick\"", "\"paper\"", "\"tralix\"", "\"custom\"", "\"advanced_bonded\"", "\"pellet\"", "\"steel\""]:
    print('"%s"' % t.replace("\\", "\\\\").replace('"', '\\"'))
PY
cp -n "$here"/corpus/* "$out/corpus/" 2>/dev/null || true
cd "$out"
ASAN_OPTIONS=detect_leaks=1 "$out/scenario_fuzz" -max_total_time="$seconds" -max_len=4096 -timeout=10 \
  -dict="$out/scenario.dict" -print_final_stats=1 "$out/corpus" 2>&1 | tail -25
