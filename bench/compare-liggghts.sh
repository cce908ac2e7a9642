#!/usr/bin/env bash
# pelletdem vs LIGGGHTS-PUBLIC 3.8, side by side in one go, on the cases of
# shared/bench/README.md. Per case: the LIGGGHTS baseline (shared/bench/liggghts/run-baseline.sh,
# REPEATS=1, 1 and 2 MPI ranks), then `pelletdem bench CASE --threads T --json` for T = 1 and 2,
# so that both codes see the same machine state. Prints one table with the ratios.
#
# Usage: bench/compare-liggghts.sh            (run it on an otherwise quiet machine)
# Env knobs:
#   CASES      pelletdem case names        (default "drum-179 drum-6000 stream")
#   THREADS    thread / rank counts        (default "1 2")
#   PELLETDEM  the pelletdem binary        (default build/client/pelletdem of this repo)
#   BASELINE   LIGGGHTS baseline folder    (default /work/shared/bench/liggghts)
#   WORK       scratch folder              (default /tmp/pelletdem-vs-liggghts)
#   REPEATS    LIGGGHTS repeats per point  (default 1)
#   TMO        timeout of one pelletdem run, s (default 1800)
#   COMMIT     the commit the pelletdem binary was built from (default: this repo's HEAD)
# Needs: liggghts (Debian package; see deploy/install-deps.sh), python3.
set -euo pipefail
HERE="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
REPO="$(cd "$HERE/.." && pwd)"
CASES="${CASES:-drum-179 drum-6000 stream}"
THREADS="${THREADS:-1 2}"
PELLETDEM="${PELLETDEM:-$REPO/build/client/pelletdem}"
BASELINE="${BASELINE:-/work/shared/bench/liggghts}"
WORK="${WORK:-/tmp/pelletdem-vs-liggghts}"
REPEATS="${REPEATS:-1}"
TMO="${TMO:-1800}"

[ -x "$PELLETDEM" ] || { echo "compare-liggghts: no pelletdem binary at $PELLETDEM (build it, or set PELLETDEM)" >&2; exit 1; }
[ -x "$BASELINE/run-baseline.sh" ] || { echo "compare-liggghts: no $BASELINE/run-baseline.sh (set BASELINE)" >&2; exit 1; }
command -v liggghts >/dev/null || { echo "compare-liggghts: liggghts not installed (apt-get install -y --no-install-recommends liggghts)" >&2; exit 1; }
command -v python3 >/dev/null || { echo "compare-liggghts: python3 needed" >&2; exit 1; }
mkdir -p "$WORK"

lig_name() {  # pelletdem case name -> run-baseline.sh case name
  case "$1" in
    drum-179) echo drum179 ;; drum-6000) echo drum6000 ;; stream) echo stream ;;
    *) echo "compare-liggghts: unknown case '$1'" >&2; exit 1 ;;
  esac
}

# ---- what ran where ----
CACHE="$(dirname "$PELLETDEM")/../CMakeCache.txt"
cache_get() { { sed -n "s/^$1:[A-Z]*=//p" "$CACHE" 2>/dev/null || true; } | head -1; }  # (a binary outside a build folder: unknown)
NATIVE="$(cache_get PELLETDEM_NATIVE)"; NATIVE="${NATIVE:-unknown}"
BTYPE="$(cache_get CMAKE_BUILD_TYPE)"; BTYPE="${BTYPE:-unknown}"
{
  echo "# date:      $(date -u +%Y-%m-%dT%H:%M:%SZ)"
  echo "# host:      $(sed -n 's/^model name[[:space:]]*: //p' /proc/cpuinfo | head -1), $(nproc) cores"
  echo "# load:      $(cut -d' ' -f1-3 /proc/loadavg) (at start)"
  echo "# liggghts:  $(cd "$WORK" && liggghts -h </dev/null 2>/dev/null | head -1 || true)"
  echo "# pelletdem: $PELLETDEM ($("$PELLETDEM" --version 2>/dev/null || echo '?'), commit ${COMMIT:-$(git -C "$REPO" rev-parse --short HEAD 2>/dev/null || echo '?')})"
  echo "# build:     CMAKE_BUILD_TYPE=$BTYPE PELLETDEM_NATIVE=$NATIVE (-march=native: $([ "$NATIVE" = ON ] && echo yes || echo no)); LIGGGHTS: Debian generic x86-64"
  echo "# cases:     $CASES; threads/ranks: $THREADS; LIGGGHTS repeats: $REPEATS"
} | tee "$WORK/header.txt" >&2

RESULTS="$WORK/results.tsv"
printf 'code\tcase\tnp\tparticles\tsteps\tseconds\trate\n' > "$RESULTS"

for c in $CASES; do
  lc="$(lig_name "$c")"
  echo "== $c: LIGGGHTS ($lc, ranks: $THREADS)" >&2
  out="$WORK/liggghts.$lc.out"
  if CASES="$lc" NPS="$THREADS" REPEATS="$REPEATS" WORK="$WORK/liggghts" \
       bash "$BASELINE/run-baseline.sh" >"$out" 2>"$WORK/liggghts.$lc.err"; then :; else
    echo "   run-baseline.sh failed (see $WORK/liggghts.$lc.err)" >&2
  fi
  # lines: <case>[_cdt]_np<N> particles steps seconds particle_steps_per_s
  awk -v c="$c" '$1 ~ /_np[0-9]+$/ { np=$1; sub(/.*_np/, "", np); printf "liggghts\t%s\t%s\t%s\t%s\t%s\t%s\n", c, np, $2, $3, $4, $5 }' \
    "$out" >> "$RESULTS"
  grep -v '^#' "$out" | sed 's/^/   /' >&2 || true
  for t in $THREADS; do
    echo "== $c: pelletdem --threads $t" >&2
    js="$WORK/pelletdem.$c.t$t.json"
    if timeout "$TMO" "$PELLETDEM" bench "$c" --threads "$t" --json >"$js" 2>"$WORK/pelletdem.$c.t$t.err"; then
      sed 's/^/   /' "$js" >&2
      python3 - "$js" >> "$RESULTS" <<'EOF'
import json, sys
r = json.load(open(sys.argv[1]))
print("pelletdem\t%s\t%d\t%.1f\t%d\t%.3f\t%.4g" % (r["case"], r["threads"], r["spheres"], r["steps"], r["seconds"], r["sphere_steps_per_s"]))
EOF
    else
      echo "   pelletdem failed (see $WORK/pelletdem.$c.t$t.err)" >&2
    fi
  done
done

echo "# load:      $(cut -d' ' -f1-3 /proc/loadavg) (at end)" | tee -a "$WORK/header.txt" >&2

python3 - "$RESULTS" "$CASES" "$THREADS" <<'EOF'
import csv, sys
rows = list(csv.DictReader(open(sys.argv[1]), delimiter="\t"))
cases, threads = sys.argv[2].split(), sys.argv[3].split()
get = {(r["code"], r["case"], r["np"]): r for r in rows}
hdr = ["case", "threads/ranks", "LIGGGHTS particles", "LIGGGHTS s", "LIGGGHTS p-steps/s",
       "pelletdem spheres", "pelletdem s", "pelletdem s-steps/s", "ratio pelletdem/LIGGGHTS"]
print("| " + " | ".join(hdr) + " |")
print("|" + "---|" * len(hdr))
for c in cases:
    for t in threads:
        l, p = get.get(("liggghts", c, t)), get.get(("pelletdem", c, t))
        f = lambda r, k, fmt: (fmt % float(r[k])) if r else "n/a"
        ratio = "%.2f" % (float(p["rate"]) / float(l["rate"])) if (l and p) else "n/a"
        print("| %s | %s | %s | %s | %s | %s | %s | %s | %s |" % (
            c, t, f(l, "particles", "%.0f"), f(l, "seconds", "%.2f"), f(l, "rate", "%.3g"),
            f(p, "particles", "%.0f"), f(p, "seconds", "%.2f"), f(p, "rate", "%.3g"), ratio))
EOF
echo "# per-run files: $WORK (results.tsv, *.json, liggghts/runs.tsv)" >&2
