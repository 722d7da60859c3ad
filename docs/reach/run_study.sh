#!/usr/bin/env bash
# The reach study of docs/reach.md: the friction table with the optimised layout, the paper's starting layout
# and each optimised tool alone; every call writes its JSON (with every search step) under docs/reach/.
set -euo pipefail
CASE=sweeps/cases/reach_well_4200.toml
MU=(--friction 0.15 --friction 0.2 --friction 0.25 --friction 0.3 --friction 0.35)
COMMON=(--wob-target "50 kN" --depths 2500:16000 "${MU[@]}")
run() { local name=$1; shift; /usr/bin/time -f "$name wall %e s" wormti reach "$CASE" "${COMMON[@]}" "$@" \
          -o "docs/reach/table_$name.json"; }
run optimised
run start --set 'tools.shaker_above_bit_m=[2460.0, 1255.0, 500.0]'
for a in 1516 900 279; do
  run "single_$a" --set 'tools.arrangement="single"' --set "tools.shaker_above_bit_m=[$a.0]"
done
