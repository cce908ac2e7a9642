#!/usr/bin/env bash
# Builds a fuzz target of tests/fuzz/ with clang's libFuzzer (ASan + UBSan) against a finished
# build's libraries and fuzzes it for a bounded time:
#   tests/fuzz/run-fuzz.sh BUILD_DIR [SECONDS=30] [TARGET=scenario_fuzz]
# scenario_fuzz: the scenario JSON parsing and validation; submit_fuzz: SubmitRun requests in
# protobuf's wire format (a scenario message or its JSON) through validation and admission.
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
target="${3:-scenario_fuzz}"
out="$build/fuzz"
corpus="$out/corpus"
[ "$target" = scenario_fuzz ] || corpus="$out/corpus-$target"
mkdir -p "$corpus"
CXX="${FUZZ_CXX:-clang++}"
hdf5_libs="$(pkg-config --libs hdf5 2>/dev/null || echo "-L/usr/lib/x86_64-linux-gnu/hdf5/serial -lhdf5")"
flags=(-std=c++20 -g -O1 -fsanitize=fuzzer,address,undefined -fno-sanitize-recover=undefined
       -I"$root" -I"$build/proto/gen" -I/usr/include/eigen3 -DSPDLOG_FMT_EXTERNAL)
"$CXX" "${flags[@]}" -o "$out/$target" "$here/$target.cpp" "$root/server/api/scenario_api.cpp" \
  "$build/server/store/libpelletdem_store.a" "$build/solver/libpelletdem_solver.a" \
  "$build/proto/libpelletdem_proto.a" $hdf5_libs -lprotobuf -lspdlog -lfmt -lgomp -lpthread
# dictionary (one per target: ctest may run both at once): every field of the scenario schema in its JSON (lowerCamel) spelling, and a few tokens
python3 - "$root/proto/pelletdem/v1/scenario.proto" > "$out/$target.dict" <<'PY'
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
if [ "$target" = scenario_fuzz ]; then
  cp -n "$here"/corpus/* "$corpus/" 2>/dev/null || true
else
  # SubmitRun requests made of the JSON corpus: each as scenario_json and as a scenario message
  mkdir -p "$out/py"
  protoc -I "$root/proto" --python_out="$out/py" pelletdem/v1/scenario.proto pelletdem/v1/service.proto
  # (Debian's python3 has python3-protobuf; a pyenv one on PATH may not)
  py=/usr/bin/python3
  [ -x "$py" ] || py=python3
  PYTHONPATH="$out/py" "$py" - "$here/corpus" "$corpus" <<'PY'
import os, sys
from google.protobuf import json_format
from pelletdem.v1 import service_pb2
src, dst = sys.argv[1], sys.argv[2]
for name in sorted(os.listdir(src)):
    text = open(os.path.join(src, name)).read()
    r = service_pb2.SubmitRunRequest(scenario_json=text)
    open(os.path.join(dst, name + ".json.pb"), "wb").write(r.SerializeToString())
    m = service_pb2.SubmitRunRequest()
    json_format.Parse(text, m.scenario)
    open(os.path.join(dst, name + ".msg.pb"), "wb").write(m.SerializeToString())
PY
fi
cd "$out"
ASAN_OPTIONS=detect_leaks=1 "$out/$target" -max_total_time="$seconds" -max_len=4096 -timeout=10 \
  -dict="$out/$target.dict" -print_final_stats=1 "$corpus" 2>&1 | tail -25
