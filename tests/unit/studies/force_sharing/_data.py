"""Small random force-sharing problems shared by the force-sharing unit tests."""

from __future__ import annotations

import numpy as np

from gaitflow.studies.force_sharing.objectives import FrameData


def random_frames(n_t: int = 8, n_j: int = 2, n_m: int = 6, seed: int = 0) -> FrameData:
    """Moment arms of mixed sign (m), force bounds from a few hundred to a few thousand N, and
    torques made by forces at 20 % of the range, so every frame is feasible with slack."""
    rng = np.random.default_rng(seed)
    arms = rng.uniform(-0.05, 0.06, (n_t, n_j, n_m))
    f0 = rng.uniform(300.0, 3000.0, n_m)
    f_min = f0 * rng.uniform(0.0, 0.05, (n_t, n_m))
    f_max = f_min + f0 * rng.uniform(0.5, 1.0, (n_t, n_m))
    torques = np.einsum("tjm,tm->tj", arms, f_min + 0.2 * (f_max - f_min))
    pcsa = f0 / 0.6e6
    return FrameData(tuple(f"m{i}" for i in range(n_m)), tuple(f"q{j}" for j in range(n_j)), arms, torques, f_min,
                     f_max, rng.normal(0.0, 0.1, (n_t, n_m)), f0, pcsa, 1059.7 * pcsa * 0.1,
                     labels={"cycle": np.repeat([0, 1], n_t // 2 + 1)[:n_t], "percent": np.arange(n_t, dtype=float)})
