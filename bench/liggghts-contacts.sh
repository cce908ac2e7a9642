#!/usr/bin/env bash
# The friction state of the contacts, pelletdem against LIGGGHTS-PUBLIC 3.8 on the same case:
# drum-6000 (6000 spheres of 6 mm) and drum-pellets (500 rigid 3-sphere pellets: LIGGGHTS'
# fix multisphere), both rotating at 50 rpm for two turns (138,800 steps) with the contacts
# sampled every 6940 steps (20 samples). Per code and case: the pair and wall contacts' mean
# |Ft| / (mu_s |Fn|) (capped at 1), the fraction at the Coulomb limit, and the spheres' sum of
# |Fn| over their sum of |Ft| (the paper's Fn/Ft); for LIGGGHTS also the fraction over the limit
# and Fn/Ft as it dumps it (it adds the tangential damping after its Coulomb test).
#
# Usage: bench/liggghts-contacts.sh     (about 6 minutes on one core)
# Env knobs: PELLETDEM (default build/client/pelletdem), BASELINE (/work/shared/bench/liggghts),
#            WORK (/tmp/pelletdem-liggghts-contacts), CASES ("drum-6000 drum-pellets")
# Needs: liggghts (apt-get install -y --no-install-recommends liggghts), python3.
set -euo pipefail
HERE="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
REPO="$(cd "$HERE/.." && pwd)"
PELLETDEM="${PELLETDEM:-$REPO/build/client/pelletdem}"
BASELINE="${BASELINE:-/work/shared/bench/liggghts}"
WORK="${WORK:-/tmp/pelletdem-liggghts-contacts}"
CASES="${CASES:-drum-6000 drum-pellets}"
STEPS=138800
EVERY=6940

[ -x "$PELLETDEM" ] || { echo "liggghts-contacts: no pelletdem binary at $PELLETDEM (build it, or set PELLETDEM)" >&2; exit 1; }
[ -f "$BASELINE/drum_common.in" ] || { echo "liggghts-contacts: no $BASELINE/drum_common.in (set BASELINE)" >&2; exit 1; }
command -v liggghts >/dev/null || { echo "liggghts-contacts: liggghts not installed (apt-get install -y --no-install-recommends liggghts)" >&2; exit 1; }
mkdir -p "$WORK"
cp "$BASELINE"/*.in "$BASELINE"/in.* "$HERE"/liggghts/in.* "$WORK"/
python3 "$BASELINE/make_meshes.py" "$WORK/meshes" >/dev/null
cd "$WORK"

for c in $CASES; do
  case "$c" in
    drum-6000)
      # the baseline's preparation (run-baseline.sh's drum6000 variables), then the segment
      liggghts -in in.drum_prep -var N 6000 -var diam 0.006 -var skin 0.0015 -var settle 20000 \
        -var restart "$WORK/drum.restart" -var rolling cdt -log drum_prep.log > drum_prep.out 2>&1
      liggghts -in in.drum_contacts -var steps $STEPS -var every $EVERY -var restart "$WORK/drum.restart" \
        -log drum_run.log > drum_run.out 2>&1
      lig=$(python3 "$HERE/liggghts_contacts.py" drum_pair.dump drum_wall.dump --after 0 --json) ;;
    drum-pellets)
      liggghts -in in.pellets_contacts -var steps $STEPS -var every $EVERY -log pellets.log > pellets.out 2>&1
      lig=$(python3 "$HERE/liggghts_contacts.py" pellets_pair.dump pellets_wall.dump --after 0 --json) ;;
    *) echo "liggghts-contacts: unknown case '$c' (drum-6000 or drum-pellets)" >&2; exit 1 ;;
  esac
  ours=$("$PELLETDEM" bench "$c" --contacts $EVERY --steps $STEPS --json)
  python3 - "$c" "$ours" "$lig" <<'PY'
import json, sys
case, ours, lig = sys.argv[1], json.loads(sys.argv[2]), json.loads(sys.argv[3])
print(f"{case}: {ours['samples']} samples (pelletdem) / {lig['samples']} (LIGGGHTS)")
print("| | pelletdem | LIGGGHTS |")
print("|---|---|---|")
for k in ("pair_contacts_per_sample", "pair_mobilisation", "pair_at_coulomb_limit", "wall_contacts_per_sample",
          "wall_mobilisation", "wall_at_coulomb_limit"):
    print(f"| {k} | {ours[k]} | {lig[k]} |")
print(f"| Fn/Ft (|Ft| capped at mu_s |Fn|) | {ours['fn_over_ft']} | {lig['fn_over_ft_capped']} |")
print(f"| Fn/Ft as the code reports it | {ours['fn_over_ft']} | {lig['fn_over_ft']} |")
print(f"| pair contacts over the limit | 0 | {lig['pair_over_coulomb_limit']} |")
print()
PY
done
