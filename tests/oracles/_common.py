"""What the oracles share (kept independent of casgear on purpose)."""
from __future__ import annotations

import numpy as np


def sort_multipliers(mu):
    """Sort eigenvalues by modulus descending, ties (to 1e-12 relative) by argument ascending.

    The oracles' own order (independent of :func:`casgear.orbits.sort_multipliers`); compare sets, or
    sort both sides with one function, when the tie rule matters."""
    mu = np.asarray(mu, dtype=complex).ravel()
    mods = np.abs(mu)
    scale = max(float(mods.max(initial=0.0)), 1e-300)
    keys = sorted(range(len(mu)), key=lambda i: (-round(mods[i] / scale, 12), float(np.angle(mu[i]))))
    return mu[keys]
