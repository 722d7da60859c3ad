"""Taichi initialisation: explicit, once per process (arch, threads, float64). Never at import time."""

from __future__ import annotations

import contextlib
import io
import os
import sys
from dataclasses import dataclass

ARCHS = ("cpu", "cuda", "vulkan")
"""cuda: NVIDIA GPUs; vulkan: the same GPU kernel through Vulkan (needs float64 shaders; Mesa's lavapipe
runs it on a CPU, which the tests use to check the GPU kernel where no GPU is present)."""


GPU_ARCHS = ("cuda", "vulkan")
"""Arches that run the GPU kernel (one thread block per instance)."""
GPU_MAX_REGISTERS = 128
"""CUDA registers per thread at most (ptxas): 512 threads x 128 fill one block's 65536. The environment
variable WORMTI_GPU_MAX_REGISTERS overrides it, for trying larger blocks (1024 threads need <= 64)."""


class BackendError(RuntimeError):
    """The requested arch cannot be used (e.g. cuda without a GPU)."""


@dataclass(frozen=True)
class BackendConfig:
    arch: str = "cpu"
    threads: int | None = None


_current: BackendConfig | None = None
_ti = None


TAICHI_LOG: list[str] = []
"""What Taichi printed (its banner, "Starting on arch=..."): kept here, not on the console, so stdout stays
clean for --json and an error stays one line; printed to stderr too when WORMTI_DEBUG is set."""


@contextlib.contextmanager
def _quiet_stdout():
    """Taichi prints its banner with plain print: collect it in TAICHI_LOG instead."""
    saved = sys.stdout
    buf = io.StringIO()
    sys.stdout = buf
    try:
        yield
    finally:
        sys.stdout = saved
        text = buf.getvalue()
        TAICHI_LOG.extend(line for line in text.splitlines() if line.strip())
        if text and os.environ.get("WORMTI_DEBUG"):
            sys.stderr.write(text)


def taichi():
    """Import taichi (banner to stderr, no network version check) and return the module."""
    global _ti
    if _ti is None:
        os.environ.setdefault("TI_SKIP_VERSION_CHECK", "ON")
        os.environ.setdefault("TI_ENABLE_TORCH", "0")
        # Taichi buffers kernel prints for notebooks whenever sys.stdout is not the console's (as under the
        # redirect below) and then wraps every kernel call; the kernels print nothing
        os.environ.setdefault("TI_ENABLE_PYBUF", "0")
        with _quiet_stdout():
            import taichi as ti
        _ti = ti
    return _ti


def init(arch: str = "cpu", threads: int | None = None) -> BackendConfig:
    """Initialise Taichi once; a later call with another config re-initialises (dropping compiled engines)."""
    global _current
    if arch not in ARCHS:
        raise BackendError(f"--arch {arch!r}: choose one of {', '.join(ARCHS)}")
    if threads is not None and threads < 1:
        raise BackendError("--threads must be >= 1")
    cfg = BackendConfig(arch, threads)
    if _current == cfg:
        return cfg
    ti = taichi()
    if _current is not None:
        ti.reset()
        from . import kernels

        kernels.drop_engines()
    kwargs = dict(default_fp=ti.f64, default_ip=ti.i32, fast_math=False, log_level=ti.WARN,
                  offline_cache=True)
    if arch == "cpu":
        # one task per instance: Taichi otherwise hands a thread blocks of >= 512 loop iterations, so a
        # batch of fewer than 512 x threads instances would run on one thread
        kwargs.update(cpu_max_num_threads=threads or os.cpu_count() or 1, make_cpu_multithreading_loop=False,
                      cpu_block_dim_adaptive=False)
        target = ti.cpu
    else:
        target = ti.cuda if arch == "cuda" else ti.vulkan
        # quiet while probing: a missing driver is reported below in one line, not as Taichi's log lines
        kwargs.update(enable_fallback=False, log_level=ti.ERROR)
        if arch == "cuda":
            # the GPU kernel runs up to MAX_BLOCK_THREADS = 512 threads per block: capping registers at
            # 65536 / 512 = 128 per thread makes such a block always launchable (spilling, not failing)
            kwargs.update(gpu_max_reg=int(os.environ.get("WORMTI_GPU_MAX_REGISTERS", GPU_MAX_REGISTERS)))
    try:
        with _quiet_stdout():
            ti.init(arch=target, **kwargs)
            if arch == "vulkan":
                _check_float64(ti)
            ti.set_logging_level(ti.WARN)
    except Exception as exc:  # Taichi raises RuntimeError and others when CUDA is missing
        _current = None
        why = str(exc).splitlines()[0][:120] if str(exc) else type(exc).__name__
        if "is not supported" in why:  # Taichi's words when the driver (libcuda / a Vulkan loader) is absent
            why = f"no {'CUDA driver and GPU' if arch == 'cuda' else 'Vulkan device'} found"
        raise BackendError(f"--arch {arch} is not available here ({why}); use --arch cpu") from None
    _current = cfg
    return cfg


def _check_float64(ti) -> None:
    """Compile and run a float64 kernel: Vulkan devices without float64 shaders fail here, not mid-run."""
    x = ti.field(ti.f64, shape=1)

    @ti.kernel
    def probe():
        x[0] = ti.sqrt(x[0] + 2.0)

    probe()
    if abs(x[0] - 2.0 ** 0.5) > 1e-15:
        raise RuntimeError("float64 arithmetic is not exact on this device")


def device_name() -> str:
    """What the current arch runs on, in words (best effort: a GPU's model, a CPU's model name)."""
    import subprocess

    arch = current_arch() or "cpu"
    try:
        if arch == "cuda":
            r = subprocess.run(["nvidia-smi", "--query-gpu=name", "--format=csv,noheader"], capture_output=True,
                               text=True, timeout=20)
            return r.stdout.strip().splitlines()[0]
        if arch == "vulkan":
            r = subprocess.run(["vulkaninfo", "--summary"], capture_output=True, text=True, timeout=20)
            names = [ln.split("=", 1)[1].strip() for ln in r.stdout.splitlines() if "deviceName" in ln]
            return names[0]
        with open("/proc/cpuinfo") as fh:
            return next(ln.split(":", 1)[1].strip() for ln in fh if ln.startswith("model name"))
    except (OSError, IndexError, StopIteration, subprocess.SubprocessError):
        return f"{arch} (model unknown)"


def current_arch() -> str | None:
    """The arch Taichi was initialised with (None before `init`)."""
    return None if _current is None else _current.arch


def threads_in_use() -> int:
    if _current is None:
        return 0
    return _current.threads or os.cpu_count() or 1
