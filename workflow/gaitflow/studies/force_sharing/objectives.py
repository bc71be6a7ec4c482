"""Force-sharing frames and the 15 candidate objectives of Becanovic et al. (2022).

Becanovic F, Miller R, et al. (2022). Force sharing problem during gait using inverse optimal
control. IEEE Robotics and Automation Letters. The direct problem per time frame t is

    min_f  sum_k w_k phi_k(theta_t, f)   s.t.  A_t f = tau_t,  f_min,t <= f <= f_max,t

with A_t the moment arms (n_joints x n_muscles, N m per N), tau_t the joint torques (N m),
f_min,t the passive (activation 0) and f_max,t the activation-1 rigid-tendon forces (N).

Every candidate objective is one of two shapes, over the n muscles of a frame, with an
elementwise affine map ``g_i = a_i f_i + b_i`` (per frame and muscle):

- *mean* terms ``phi = (sum_i h_i)^(1/p)``, ``h_i = c1_i g_i + c2_i g_i^2 + c3_i g_i^3``
  (the 1/n of the mean is folded into the c's);
- *max* terms ``phi = max_i g_i`` (solved with an epigraph variable, :mod:`gaitflow.studies.force_sharing.direct`).

The 15 of the study (act = (f - f_min)/(f_max - f_min); pcsa = f0 / sigma with the specific
tension sigma (config, default 0.6 MPa as Rajagopal et al. 2016); m = rho pcsa l_opt with
rho = 1059.7 kg/m^3; vmt the musculotendon lengthening speed; tau_max,i = ||A_t e_i f_max,i||_1):

    1-4   mean(f); (mean(f^2))^(1/2); (mean(f^3))^(1/3); max(f)
    5-8   the same of act
    9-12  the same of f/pcsa
    13    (mean((f vmt)^2))^(1/2)
    14    (mean((f / tau_max)^2))^(1/2)
    15    (mean(m/2 ((f - f_min)/f0 + ((f - f_min)/pcsa)^2)))^(1/2)

The phis have very different units and sizes (N, Pa, W, 1), so the identification uses them
*normalised*: each phi_k divided by a data scale s_k, the mean over the frames of phi_k at the
mid-range force f = (f_min + f_max)/2 (:func:`objective_scales`). Weights are reported for the
normalised objectives.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field, replace

import numpy as np

from gaitflow.errors import DataError

__all__ = [
    "SPECIFIC_TENSION_PA",
    "MUSCLE_DENSITY_KG_M3",
    "OBJECTIVE_NAMES",
    "FrameData",
    "Term",
    "candidate_objectives",
    "evaluate_terms",
    "objective_scales",
    "normalised",
]

#: specific tension (Pa) turning max isometric force into PCSA (Rajagopal et al. 2016: 60 N/cm^2).
SPECIFIC_TENSION_PA = 0.6e6
#: muscle density (kg/m^3; Ward and Lieber 2005).
MUSCLE_DENSITY_KG_M3 = 1059.7

OBJECTIVE_NAMES = tuple(f"phi_{k}" for k in range(1, 16))


@dataclass(frozen=True)
class FrameData:
    """The direct problem's data for n_t frames, n_j joints, n_m muscles (SI).

    ``moment_arms`` (n_t, n_j, n_m) m, ``torques`` (n_t, n_j) N m, ``f_min``/``f_max``
    (n_t, n_m) N, ``vmt`` (n_t, n_m) m/s; per muscle ``f0`` (max isometric force, N),
    ``pcsa`` (m^2), ``mass`` (kg)."""

    muscles: tuple[str, ...]
    coordinates: tuple[str, ...]
    moment_arms: np.ndarray
    torques: np.ndarray
    f_min: np.ndarray
    f_max: np.ndarray
    vmt: np.ndarray
    f0: np.ndarray
    pcsa: np.ndarray
    mass: np.ndarray
    labels: dict[str, np.ndarray] = field(default_factory=dict)  # per frame: cycle, percent, ...

    def __post_init__(self) -> None:
        a = np.asarray(self.moment_arms, dtype=float)
        if a.ndim != 3:
            raise DataError(f"moment_arms must be (frames, joints, muscles), got shape {a.shape}", key="moment_arms")
        n_t, n_j, n_m = a.shape
        expect = {"torques": (n_t, n_j), "f_min": (n_t, n_m), "f_max": (n_t, n_m), "vmt": (n_t, n_m),
                  "f0": (n_m,), "pcsa": (n_m,), "mass": (n_m,)}
        object.__setattr__(self, "moment_arms", a)
        for name, shape in expect.items():
            value = np.asarray(getattr(self, name), dtype=float)
            if value.shape != shape:
                raise DataError(f"{name} must have shape {shape}, got {value.shape}", key=name)
            if not np.all(np.isfinite(value)):
                raise DataError(f"{name} has non-finite values", key=name)
            object.__setattr__(self, name, value)
        if len(self.muscles) != n_m or len(self.coordinates) != n_j:
            raise DataError(f"{len(self.muscles)} muscle / {len(self.coordinates)} coordinate names for "
                            f"{n_m} muscles / {n_j} joints", key="muscles")
        if np.any(self.f_max <= self.f_min):
            t, i = np.argwhere(self.f_max <= self.f_min)[0]
            raise DataError(f"f_max <= f_min for muscle {self.muscles[i]} at frame {t}", key="f_max")
        object.__setattr__(self, "muscles", tuple(self.muscles))
        object.__setattr__(self, "coordinates", tuple(self.coordinates))

    @property
    def n_frames(self) -> int:
        return self.moment_arms.shape[0]

    @property
    def n_muscles(self) -> int:
        return self.moment_arms.shape[2]

    def subset(self, rows: np.ndarray | Sequence[int] | Sequence[bool]) -> FrameData:
        """The frames ``rows`` (indices or a boolean mask)."""
        idx = np.arange(self.n_frames)[np.asarray(rows)] if np.asarray(rows).dtype == bool else np.asarray(rows, int)
        return replace(self, moment_arms=self.moment_arms[idx], torques=self.torques[idx], f_min=self.f_min[idx],
                       f_max=self.f_max[idx], vmt=self.vmt[idx],
                       labels={k: np.asarray(v)[idx] for k, v in self.labels.items()})

    def activation(self, forces: np.ndarray) -> np.ndarray:
        """(f - f_min) / (f_max - f_min)."""
        return (np.asarray(forces, dtype=float) - self.f_min) / (self.f_max - self.f_min)


@dataclass(frozen=True)
class Term:
    """One candidate objective (see the module docstring): g = a f + b per (frame, muscle);
    ``kind`` "mean": phi = (sum_i c1 g + c2 g^2 + c3 g^3)^(1/root); "max": phi = max_i g."""

    name: str
    kind: str
    a: np.ndarray
    b: np.ndarray
    c1: np.ndarray | None = None
    c2: np.ndarray | None = None
    c3: np.ndarray | None = None
    root: float = 1.0

    def __post_init__(self) -> None:
        if self.kind not in ("mean", "max"):
            raise ValueError(f"Term kind must be 'mean' or 'max', got {self.kind!r}")
        shape = np.shape(self.a)
        for name in ("b", "c1", "c2", "c3"):
            value = getattr(self, name)
            if value is None:
                if self.kind == "mean":
                    object.__setattr__(self, name, np.zeros(shape))
                continue
            object.__setattr__(self, name, np.broadcast_to(np.asarray(value, dtype=float), shape).copy())
        object.__setattr__(self, "a", np.asarray(self.a, dtype=float))

    def inner(self, forces: np.ndarray) -> np.ndarray:
        """Per frame: sum_i h_i (mean terms) or max_i g_i (max terms), at forces (n_t, n_m)."""
        g = self.a * np.asarray(forces, dtype=float) + self.b
        if self.kind == "max":
            return g.max(axis=1)
        return (self.c1 * g + self.c2 * g**2 + self.c3 * g**3).sum(axis=1)

    def values(self, forces: np.ndarray) -> np.ndarray:
        """phi per frame (numpy) at forces (n_t, n_m)."""
        inner = self.inner(forces)
        if self.kind == "max":
            return inner
        return np.maximum(inner, 0.0) ** (1.0 / self.root)

    def scaled(self, scale: float) -> Term:
        """phi / scale."""
        if self.kind == "max":
            return replace(self, a=self.a / scale, b=self.b / scale)
        s = scale**self.root
        return replace(self, c1=self.c1 / s, c2=self.c2 / s, c3=self.c3 / s)


def _mean_power(name: str, a: np.ndarray, b: np.ndarray, p: int, n: int) -> Term:
    zeros = np.zeros_like(a)
    coeff = np.full_like(a, 1.0 / n)
    c = [zeros, zeros, zeros]
    c[p - 1] = coeff
    return Term(name, "mean", a, b, c[0], c[1], c[2], root=float(p))


def candidate_objectives(data: FrameData) -> list[Term]:
    """The 15 candidate objectives of the study (physical units), in order phi_1..phi_15."""
    n_t, n_m = data.n_frames, data.n_muscles
    one = np.ones((n_t, n_m))
    zero = np.zeros((n_t, n_m))
    span = data.f_max - data.f_min
    groups = [(one, zero), (1.0 / span, -data.f_min / span), (one / data.pcsa, zero)]
    terms: list[Term] = []
    for a, b in groups:
        k0 = len(terms)
        for p in (1, 2, 3):
            terms.append(_mean_power(f"phi_{k0 + p}", a, b, p, n_m))
        terms.append(Term(f"phi_{k0 + 4}", "max", a, b))
    terms.append(_mean_power("phi_13", data.vmt, zero, 2, n_m))
    tau_max = np.abs(data.moment_arms).sum(axis=1) * data.f_max  # ||A_t e_i f_max,i||_1
    tau_max = np.maximum(tau_max, 1e-12)
    terms.append(_mean_power("phi_14", 1.0 / tau_max, zero, 2, n_m))
    # phi_15: g = f - f_min, h = m/2 (g/f0 + (g/pcsa)^2) / n
    c1 = one * data.mass / (2.0 * data.f0) / n_m
    c2 = one * data.mass / (2.0 * data.pcsa**2) / n_m
    terms.append(Term("phi_15", "mean", one, -data.f_min, c1, c2, zero, root=2.0))
    return terms


def evaluate_terms(terms: Sequence[Term], forces: np.ndarray) -> np.ndarray:
    """(n_t, K) values of the terms at forces (n_t, n_m)."""
    return np.column_stack([t.values(forces) for t in terms])


def objective_scales(data: FrameData, terms: Sequence[Term]) -> np.ndarray:
    """s_k: mean over frames of phi_k at the mid-range force (f_min + f_max)/2."""
    scales = evaluate_terms(terms, 0.5 * (data.f_min + data.f_max)).mean(axis=0)
    if np.any(~np.isfinite(scales) | (scales <= 0)):
        bad = [t.name for t, s in zip(terms, scales) if not (np.isfinite(s) and s > 0)]
        raise DataError(f"objective scales not positive for {bad} (all-zero data?)", key="objectives")
    return scales


def normalised(terms: Sequence[Term], scales: np.ndarray) -> list[Term]:
    return [t.scaled(float(s)) for t, s in zip(terms, scales)]
