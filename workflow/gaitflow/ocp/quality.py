"""Is a simulated half gait cycle a walking gait? Measures from a solution's trajectories.

- mean vertical ground reaction over the cycle in body weights (trapezoidal mean of both feet;
  about 1 for walking: the body neither rises nor falls on average);
- support pattern: fraction of mesh points in double support (both feet loaded), single support
  and flight, a foot being loaded above ``threshold_n``;
- foot sliding: the largest horizontal speed of a contact sphere that stands on the ground
  (its foot loaded above ``sliding_load_n``, the sphere within ``sliding_height_m`` of the
  floor and moving vertically slower than 0.1 m/s).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pandas as pd
import pinocchio as pin

__all__ = ["gait_quality"]


def gait_quality(gait: Any, table: pd.DataFrame, *, threshold_n: float = 20.0, sliding_load_n: float = 100.0,
                 sliding_height_m: float = 0.005) -> dict[str, float]:
    """Walking-gait measures of a solution table (columns: coordinates, `<c>.speed`,
    `grf_r.fy`, `grf_l.fy`) for the GaitModel ``gait`` it was solved with."""
    model = gait.model
    weight = gait.weight
    right, left = table["grf_r.fy"].to_numpy(), table["grf_l.fy"].to_numpy()
    total = right + left
    time = table["time"].to_numpy()
    mean_fy = float(np.trapezoid(total, time) / (time[-1] - time[0])) if time[-1] > time[0] else float(total[0])
    loaded_r, loaded_l = right > threshold_n, left > threshold_n
    pm = model.pin_model
    data = pm.createData()
    sliding = 0.0
    names = list(model.independent)
    for k in range(len(table)):
        q = table[names].iloc[k].to_numpy(dtype=float)
        qd = table[[f"{c}.speed" for c in names]].iloc[k].to_numpy(dtype=float)
        qp, vp, _ = model.q_pin_motion(q, qd, np.zeros_like(q))
        pin.forwardKinematics(pm, data, qp, vp)
        pin.updateFramePlacements(pm, data)
        for contact in gait.contacts.values():
            sphere = model.contact_spheres[contact.sphere]
            side = "r" if sphere.body.endswith("_r") else "l"
            if table[f"grf_{side}.fy"].iloc[k] < sliding_load_n:
                continue
            frame = pm.getFrameId(contact.sphere)
            v = pin.getFrameVelocity(pm, data, frame, pin.LOCAL_WORLD_ALIGNED).linear
            height = data.oMf[frame].translation[1] - sphere.radius
            if height < sliding_height_m and abs(v[1]) < 0.1:
                sliding = max(sliding, float(abs(v[0])))
    return {"mean_vertical_grf_bw": mean_fy / weight,
            "double_support_fraction": float(np.mean(loaded_r & loaded_l)),
            "single_support_fraction": float(np.mean(loaded_r ^ loaded_l)),
            "flight_fraction": float(np.mean(~loaded_r & ~loaded_l)),
            "max_sliding_speed_m_s": sliding}
