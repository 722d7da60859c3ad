"""Advancing a batch: the Taichi runtime (backend), the CPU and GPU kernels, the NumPy reference. No I/O."""
