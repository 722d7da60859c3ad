#!/usr/bin/env bash
# Issue 6's GPU checks in one run, on an offline machine with an NVIDIA GPU and CPython 3.12:
#   1. the CPU/GPU agreement test (tests/test_gpu.py, cuda), 2. `wormti bench --arch cuda` (B = 1024, 8192,
#   32768 at N = 841, float64), 3. the same at B = 32768 with other block shapes.
# Prepare with scripts/gpu-wheels.sh; then run from the repository root: bash scripts/gpu-check.sh
# (with the device tool: carry [".whl"], timeout_s 590; about 5 minutes, each step has its own timeout and
# writes its file as it ends, so what finished comes back even if the call is cut short).
# Writes to $OUT (default ./gpu-check-out): check.log, tests.log, bench.json, bench-rotation.json,
# bench-rotation-block-1024.json, bench-block-<T>.json.
# A dry run on a CPU through lavapipe: NO_INSTALL=1 ARCH=vulkan BENCH="--instances 8 --nodes 101 --steps 50" \
#   ROT_BENCH="--instances 8 --nodes 101 --steps 50" BLOCK_BENCH="--instances 8 --nodes 101 --steps 50" \
#   BLOCKS=64:128 bash scripts/gpu-check.sh
set -uo pipefail
ARCH=${ARCH:-cuda}
BENCH=${BENCH:-}
BLOCK_BENCH=${BLOCK_BENCH:---instances 32768}
OUT=${OUT:-$PWD/gpu-check-out}
mkdir -p "$OUT"
exec > >(tee "$OUT/check.log") 2>&1
export PYTHONUNBUFFERED=1 TI_SKIP_VERSION_CHECK=ON
if [ -z "${NO_INSTALL:-}" ]; then
    SITE=/tmp/wormti-site
    python3 -m pip install -q --no-index --no-deps --no-compile --no-cache-dir --upgrade --target "$SITE" \
        .whl/*.whl || { echo "wheel install failed"; exit 1; }
    export PYTHONPATH=$SITE
    if ! python3 -m pip install -q --no-index --no-deps --no-build-isolation --no-compile --upgrade \
            --target "$SITE" .; then
        echo "wormti did not install (setuptools too old?): running it from the tree"
        export PYTHONPATH=$SITE:$PWD
    fi
fi
# the command through this python3 (a console script elsewhere on PATH may belong to another Python)
mkdir -p /tmp/wormti-bin
cat > /tmp/wormti-bin/wormti <<'PY'
#!/bin/sh
exec python3 -c "import sys
sys.argv[0] = 'wormti'
from wormti_cli.main import main
main()" "$@"
PY
chmod +x /tmp/wormti-bin/wormti
export PATH=/tmp/wormti-bin:$PATH
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv || true
python3 -c "import numpy, taichi; print('numpy', numpy.__version__, 'taichi', taichi.__version__)"
date +%T; echo "== agreement test"
timeout 240 python3 -m pytest -q -rs -s -p no:cacheprovider tests/test_gpu.py -k "$ARCH or sine" 2>&1 | tee "$OUT/tests.log"
date +%T; echo "== bench (defaults)"
timeout 300 wormti bench --arch "$ARCH" $BENCH --json > "$OUT/bench.json"; echo "rc=$?"; cat "$OUT/bench.json"; echo
# rotation (engineering.md §18): the turning kernel against the axial one on the same batch (never measured on a GPU)
date +%T; echo "== bench --rotation rocking ${ROT_BENCH:---instances 1024 --steps 500}"
timeout 150 wormti bench --arch "$ARCH" --rotation rocking ${ROT_BENCH:---instances 1024 --steps 500} --reference-steps 5 \
    --json > "$OUT/bench-rotation.json"; echo "rc=$?"; cat "$OUT/bench-rotation.json"; echo
# the same at one node per thread (864 threads for N = 841: fewer registers per thread than 448 x 2, whose turning
# kernel holds ~44 per-node values per node and spills at the default cap of 128)
date +%T; echo "== bench --rotation rocking, block threads 1024, registers 72"
WORMTI_GPU_MAX_REGISTERS=72 timeout 120 wormti bench --arch "$ARCH" --rotation rocking \
    ${ROT_BENCH:---instances 1024 --steps 500} --block-threads 1024 --reference-steps 5 --json \
    > "$OUT/bench-rotation-block-1024.json"; echo "rc=$?"; cat "$OUT/bench-rotation-block-1024.json"; echo
# other block shapes (N = 841: the default 512 cap runs 448 threads x 2 nodes): 224 x 4 at the default
# register cap, and 864 x 1, which needs <= 72 registers per thread (more spilling) to launch
for spec in ${BLOCKS:-256:128 1024:72}; do
    T=${spec%%:*}; R=${spec##*:}
    date +%T; echo "== bench $BLOCK_BENCH, block threads $T, registers $R"
    WORMTI_GPU_MAX_REGISTERS=$R timeout 120 wormti bench --arch "$ARCH" $BLOCK_BENCH --block-threads "$T" \
        --reference-steps 5 --json > "$OUT/bench-block-$T.json"; echo "rc=$?"; cat "$OUT/bench-block-$T.json"; echo
done
date +%T
