"""model.md §3, §6's contact force and friction law in plain NumPy: the reference's (`reference.py`) and the
turning reference's (`reference_rotation.py`) axial law, written once."""

from __future__ import annotations

import numpy as np

from ..numerics.batch import STICK_SLIP, STICK_TOLERANCE


def _sgn(x):
    return (x > 0).astype(float) - (x < 0).astype(float)


def contact(tn, ka, kp, lat, sign):
    return np.sqrt((tn * ka - sign * lat) ** 2 + (tn * kp) ** 2)


def helical_on(tn, critical_n):
    """Where the compression -T reaches the helical limit F_h (engineering.md §14)."""
    return -tn >= critical_n


def friction_update(q, nf, mus, mud, v_old, invd, law: int):
    """Velocity after the friction decision of spec §4 (stick_slip) or Eq 11/21 (seed_literal)."""
    if law == STICK_SLIP:
        so = _sgn(v_old)
        vs = (q - mud * nf * so) * invd
        keep = (so != 0) & (vs * so > 0)
        vb = (q - mud * nf * _sgn(q)) * invd
        stick = np.abs(q) <= mus * nf * (1.0 + STICK_TOLERANCE)
        return np.where(keep, vs, np.where(stick, 0.0, vb))
    mu = np.where(v_old <= 0, mus, mud)
    return (q - _sgn(v_old) * mu * nf) * invd


def friction_force(q, v_new, nf, mus, mud, v_old, law: int):
    """The friction the update applied (N, positive uphole, i.e. against downhole motion; engineering.md §12):
    stick_slip: Q when the node sticks, +-mu_d N along its new motion when it slides (kept or broken away, the
    motion's sign is the friction's); seed_literal: Eq 11/21's sgn(v_old) mu N."""
    if law == STICK_SLIP:
        mudn = mud * nf
        return np.where(v_new == 0, q, np.where(v_new > 0, mudn, -mudn))
    return _sgn(v_old) * np.where(v_old <= 0, mus, mud) * nf
