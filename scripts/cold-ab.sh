#!/usr/bin/env bash
# The cold start of two source trees, alternated: `wormti run --json --no-plot` (the default case) with an empty
# kernel cache, then again warm, tree after tree, ROUNDS times, so a shared machine's drift falls on both.
#
#     scripts/cold-ab.sh BASE_TREE NEW_TREE [ROUNDS]      (e.g. a `git worktree add --detach /tmp/base ff2ed0e`)
#
# Run it with the Python of an environment that has wormti's dependencies (`.venv/bin/python` by default: set PY).
# Each tree's own packages are imported through PYTHONPATH. Prints one line per tree and round: cold and warm wall
# seconds and the kernels the cold run left in its cache.
set -euo pipefail
base=$(cd "$1" && pwd); new=$(cd "$2" && pwd); rounds=${3:-3}
py=${PY:-$(pwd)/.venv/bin/python}
for ((i = 1; i <= rounds; i++)); do
  for tree in "$base" "$new"; do
    c=$(mktemp -d)
    t0=$(date +%s.%N)
    (cd "$c" && WORMTI_CACHE_DIR=$c/cache TI_OFFLINE_CACHE_FILE_PATH=$c/cache PYTHONPATH=$tree \
      "$py" -m wormti_cli.main run --json --no-plot -o "$c/r.h5" >/dev/null)
    t1=$(date +%s.%N)
    (cd "$c" && WORMTI_CACHE_DIR=$c/cache TI_OFFLINE_CACHE_FILE_PATH=$c/cache PYTHONPATH=$tree \
      "$py" -m wormti_cli.main run --json --no-plot -o "$c/r.h5" >/dev/null)
    t2=$(date +%s.%N)
    printf '%s round %d: cold %.1f s, warm %.1f s, %d kernels cached\n' "$tree" "$i" \
      "$(echo "$t1 - $t0" | bc)" "$(echo "$t2 - $t1" | bc)" "$(find "$c/cache" -name '*.tic' | wc -l)"
    rm -rf "$c"
  done
done
