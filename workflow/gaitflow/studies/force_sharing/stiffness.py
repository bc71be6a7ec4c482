"""Joint stiffness from muscle forces (Becanovic et al. 2022, after Pfeifer et al. 2012).

With moment arms r_ji = -d l_i / d theta_j and tau_j = sum_i r_ji F_i(a_i, l_i, v_i):

    K_tj = -d tau_j / d theta_j = -sum_i ( d r_tji / d theta_tj  F_ti  -  r_tji^2  dF_ti / d l_MT,ti )

at constant activation (dF/dl_MT of a rigid-tendon DeGroote muscle is affine in activation:
dF/dl = dF_min/dl + a (dF_max/dl - dF_min/dl), both columns of the frames table).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pandas as pd

__all__ = ["joint_stiffness"]


def joint_stiffness(frames: pd.DataFrame, muscles: Sequence[str], coordinates: Sequence[str],
                    forces: np.ndarray) -> np.ndarray:
    """K (n_t, n_j) in N m/rad for forces (n_t, n_m) at the frames' rows (same order)."""
    f = np.asarray(forces, dtype=float)

    def cols(fmt: str) -> np.ndarray:
        return frames[[fmt.format(m) for m in muscles]].to_numpy(float)

    f_min, f_max = cols("{}.f_min"), cols("{}.f_max")
    act = (f - f_min) / (f_max - f_min)
    dfdl = cols("{}.dfmin_dlmt") + act * (cols("{}.dfmax_dlmt") - cols("{}.dfmin_dlmt"))
    out = np.zeros((len(frames), len(coordinates)))
    for j, c in enumerate(coordinates):
        r = frames[[f"{m}.r.{c}" for m in muscles]].to_numpy(float)
        dr = frames[[f"{m}.dr.{c}" for m in muscles]].to_numpy(float)
        out[:, j] = -np.sum(dr * f - r**2 * dfdl, axis=1)
    return out
