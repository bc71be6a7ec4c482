"""SYNTHETIC reference muscle forces for force-sharing IOC (no public EMG-driven forces ship).

- *consistent*: the exact optimum of the direct problem with a known hybrid objective per phase
  (weights on the normalised phi_1..phi_15; config ``synthetic.weights``);
- *inconsistent*: the consistent forces times seeded perturbations that model measurement noise
  and model error: a gain exp(sigma_cycle * e_ci) per cycle c and muscle i, and a factor
  exp(sigma_frame * e_tci) per frame, clipped into [f_min, f_max] (the torque constraints then no
  longer hold exactly).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from gaitflow.studies.force_sharing.objectives import OBJECTIVE_NAMES, FrameData

__all__ = ["SYNTHETIC_LABEL", "weight_vector", "perturb"]

SYNTHETIC_LABEL = "SYNTHETIC"


def weight_vector(weights: Mapping[str, float], n: int = len(OBJECTIVE_NAMES)) -> np.ndarray:
    """{'w5': 0.22, ...} or {'phi_5': 0.22, ...} -> weights on the simplex (length n)."""
    w = np.zeros(n)
    for key, value in weights.items():
        k = int(str(key).lstrip("wphi_"))
        if not 1 <= k <= n:
            raise ValueError(f"weight {key!r}: index outside 1..{n}")
        w[k - 1] = float(value)
    if w.sum() <= 0 or np.any(w < 0):
        raise ValueError(f"weights must be >= 0 and not all zero: {dict(weights)}")
    return w / w.sum()


def perturb(data: FrameData, forces: np.ndarray, cycles: Sequence[Any], *, sigma_cycle: float, sigma_frame: float,
            seed: int) -> np.ndarray:
    """Inconsistent forces from consistent ones (see the module docstring)."""
    rng = np.random.default_rng(seed)
    cycles = np.asarray(cycles)
    out = np.asarray(forces, dtype=float).copy()
    for c in np.unique(cycles):
        rows = cycles == c
        gain = np.exp(sigma_cycle * rng.standard_normal(data.n_muscles))
        frame = np.exp(sigma_frame * rng.standard_normal((int(rows.sum()), data.n_muscles)))
        out[rows] = out[rows] * gain[None, :] * frame
    return np.clip(out, data.f_min, data.f_max)
