#!/usr/bin/env bash
# Fetch, on a machine with network, the wheels that scripts/gpu-check.sh installs on an offline GPU machine
# (CPython 3.12, x86-64; its image already has numpy, h5py, click, matplotlib, xarray, scipy, tqdm, pytest).
# Into .whl/ (git-ignored, ~57 MB: within the 64 MiB that may travel with the working tree).
set -euo pipefail
cd "$(dirname "$0")/.."
python3 -m pip download -q --no-deps --only-binary=:all: --python-version 3.12 --implementation cp \
    --platform manylinux_2_28_x86_64 --platform manylinux_2_27_x86_64 --platform manylinux_2_17_x86_64 \
    --platform manylinux2014_x86_64 -d .whl taichi==1.7.4 dill tomli-w h5netcdf filelock
ls -la .whl
