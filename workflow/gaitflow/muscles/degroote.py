"""The DeGroote-Fregly 2016 Hill-type muscle, as OpenSim's ``DeGrooteFregly2016Muscle``.

De Groote F, Kinney AL, Rao AV, Fregly BJ (2016). Evaluation of direct collocation optimal
control problem formulations for solving the muscle redundancy problem. Ann Biomed Eng
44(10):2922-2936. doi:10.1007/s10439-016-1591-9

The curves, coefficients and the musculotendon relations are those of opensim-core
(``OpenSim/Actuators/DeGrooteFregly2016Muscle.h/.cpp``, OpenSim 4.6), which departs from the
paper's supplement in a few places; every departure is listed below and followed here, so the
numbers agree with OpenSim (the unit tests hold them to 1e-12):

- **active force-length** (sum of three Gaussian-like terms; the supplement's denominator is
  not squared, a typo)::

      f_L(l) = sum_i b1i exp(-0.5 (x - b2i)^2 / (b3i + b4i x)^2),  x = (l - 1) / w + 1

  with OpenSim's coefficients (b11 adjusted so that f_L(1) = 1) and the width scale ``w``
  (``active_force_width_scale``, default 1).
- **passive force-length**, shifted to be zero at the minimum normalised fibre length
  l_min = 0.2 (the paper's curve is zero at l = 1 and negative below)::

      f_PE(l) = (exp(kPE (l - 1) / e0) - exp(kPE (l_min - 1) / e0)) / (exp(kPE) - exp(kPE (l_min - 1) / e0))

  kPE = 4, e0 = ``passive_fiber_strain_at_one_norm_force`` (default 0.6): f_PE(1 + e0) = 1.
- **force-velocity** ``f_V(v) = d1 log(d2 v + d3 + sqrt((d2 v + d3)^2 + 1)) + d4``, d1 and d4
  re-solved by OpenSim so the curve passes exactly through (-1, 0) and (0, 1); its inverse
  ``v = (sinh((f - d4) / d1) - d3) / d2`` (the supplement misses the ``- d3``).
- **tendon force-length** ``f_T(l) = c1 exp(kT (l - c2)) - c3`` with OpenSim's c1 = 0.2,
  c2 = 1, c3 = 0.2 (the paper: 0.2, 0.995, 0.25), so f_T(1) = 0; kT follows from
  ``tendon_strain_at_one_norm_force`` e_T (default 0.049, the paper used kT = 35)::

      kT = log((1 + c3) / c1) / (1 + e_T - c2)       (= log 6 / 0.049 = 36.566 by default)

  so that f_T(1 + e_T) = 1; inverse ``l = log((f + c3) / c1) / kT + c2``.
- **fibre damping** (OpenSim's addition): a force F_max * d * v~_M along the fibre,
  d = ``fiber_damping`` (OpenSim's default 0; 2D_gait.osim uses 0.01).
- **pennation**, constant muscle thickness: w = l_opt sin(alpha_opt),
  l_M = sqrt((l_MT - l_T)^2 + w^2), cos(alpha) = (l_MT - l_T) / l_M, sin(alpha) = w / l_M;
  fibre velocity v_M = (v_MT - v_T) cos(alpha), normalised by v_max l_opt.
- **fibre force** F_M = F_max (a f_L f_V + f_PE + d v~_M); tendon force F_T = F_M cos(alpha)
  for a rigid tendon (l_T = l_Ts), F_max f~_T for a compliant one.
- **tendon compliance** with the normalised tendon force f~_T as state, as Moco does it:
  *implicit* (its derivative is a control and the equilibrium residual
  ``f~_T - (a f_L f_V + f_PE + d v~_M) cos(alpha) = 0`` a path constraint; the tendon velocity
  comes from the derivative, ``v~_T = (df~_T/dt) / f_T'(l~_T)``) or *explicit* (f_V solved from
  the equilibrium *without the damping term*, ``f_V = (f~_T / cos(alpha) - f_PE) / (a f_L)``,
  inverted to v~_M, then ``df~_T/dt = f_T'(l~_T) (v_MT - v_M / cos(alpha)) / l_Ts``; exactly
  OpenSim's explicit mode, whose residual is the damping force when d > 0).
- **activation dynamics** (De Groote et al. 2016, eq. 1-2 of the supplement)::

      f = 0.5 tanh(b (e - a)),  z = 0.5 + 1.5 a
      da/dt = [(f + 0.5) / (tau_a z) + (0.5 - f) z / tau_d] (e - a)

  b = ``activation_dynamics_smoothing``: OpenSim's default is 0.1 (the value the Moco
  implementation always used), with which the switch is barely active and both rates blend;
  OpenSim recommends 10, which :func:`activation_dynamics` takes by default. Note that OpenSim
  4.6 evaluates tau_a, tau_d and b into ``static`` variables on the first call in a process,
  so all its DeGrooteFregly2016Muscles then use the first muscle's values (the tests keep them
  equal across muscles).

Backends: every function takes numpy arrays (broadcast against the per-muscle parameters
along the last axis, e.g. (n_frames, n_muscles)) or CasADi SX/MX/DM column vectors (one entry
per muscle, or 1x1); the same code builds both, casadi is imported on first symbolic use only.
Units: SI (m, m/s, N, s, rad); "normalised" quantities are as in OpenSim (fibre length by l_opt,
fibre velocity by v_max l_opt, tendon length by l_Ts, forces by F_max).
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from gaitflow.errors import DataError, ModelError, SolverError
from gaitflow.symbolic.backend import backend_of, is_casadi

__all__ = [
    "ACTIVE_FORCE_LENGTH_COEFFICIENTS",
    "FORCE_VELOCITY_COEFFICIENTS",
    "TENDON_COEFFICIENTS",
    "KPE",
    "MIN_NORMALIZED_FIBER_LENGTH",
    "MAX_NORMALIZED_FIBER_LENGTH",
    "MIN_NORMALIZED_TENDON_FORCE",
    "MAX_NORMALIZED_TENDON_FORCE",
    "OPENSIM_DEFAULTS",
    "MuscleSet",
    "active_force_length",
    "passive_force_length",
    "force_velocity",
    "force_velocity_inverse",
    "tendon_force_length",
    "tendon_force_length_inverse",
    "tendon_force_length_derivative",
    "tendon_stiffness_parameter",
    "rigid_tendon_force",
    "force_bounds",
    "compliant_tendon_force",
    "equilibrium_residual",
    "explicit_tendon_force_derivative",
    "equilibrium_normalized_tendon_force",
    "activation_dynamics",
    "read_degroote_properties",
]

# --------------------------------------------------------------------------------------------
# coefficients (opensim-core DeGrooteFregly2016Muscle.h)
# --------------------------------------------------------------------------------------------

#: (b1, b2, b3, b4) of the three Gaussian-like terms of the active force-length curve.
ACTIVE_FORCE_LENGTH_COEFFICIENTS = (
    (0.8150671134243542, 1.055033428970575, 0.162384573599574, 0.063303448465465),
    (0.433004984392647, 0.716775413397760, -0.029947116970696, 0.200356847296188),
    (0.1, 1.0, 0.353553390593274, 0.0),  # b33 = 0.5 sqrt(0.5)
)
#: (d1, d2, d3, d4) of the force-velocity curve (d1, d4 re-solved by OpenSim).
FORCE_VELOCITY_COEFFICIENTS = (-0.3211346127989808, -8.149, -0.374, 0.8825327733249912)
#: (c1, c2, c3) of the tendon force-length curve (OpenSim; the paper has 0.2, 0.995, 0.25).
TENDON_COEFFICIENTS = (0.200, 1.0, 0.200)
#: exponential shape factor of the passive force-length curve.
KPE = 4.0
MIN_NORMALIZED_FIBER_LENGTH = 0.2
MAX_NORMALIZED_FIBER_LENGTH = 1.8
MIN_NORMALIZED_TENDON_FORCE = 0.0
MAX_NORMALIZED_TENDON_FORCE = 5.0

#: OpenSim's defaults of the DeGrooteFregly2016Muscle-specific properties.
OPENSIM_DEFAULTS: dict[str, Any] = {
    "fiber_damping": 0.0,
    "active_force_width_scale": 1.0,
    "passive_fiber_strain_at_one_norm_force": 0.6,
    "tendon_strain_at_one_norm_force": 0.049,
    "activation_dynamics_smoothing": 0.1,
    "ignore_passive_fiber_force": False,
    "ignore_tendon_compliance": False,
    "tendon_compliance_dynamics_mode": "explicit",
}
_FLOAT_PROPERTIES = ("fiber_damping", "active_force_width_scale", "passive_fiber_strain_at_one_norm_force",
                     "tendon_strain_at_one_norm_force", "activation_dynamics_smoothing")
_BOOL_PROPERTIES = ("ignore_passive_fiber_force", "ignore_tendon_compliance")

# --------------------------------------------------------------------------------------------
# curves
# --------------------------------------------------------------------------------------------


def _gaussian_like(x: Any, b1: float, b2: float, b3: float, b4: float, be: Any) -> Any:
    return b1 * be.exp(-0.5 * (x - b2) ** 2 / (b3 + b4 * x) ** 2)


def _curve_inputs(x: Any, *params: Any) -> tuple[Any, Any, list[Any]]:
    be = backend_of(x, *params)
    out = [p if is_casadi(p) else (be.param(p) if np.ndim(p) else float(p)) for p in params]
    return be, be.value(x), out


def active_force_length(lm_norm: Any, width_scale: Any = 1.0) -> Any:
    """Active force-length multiplier f_L at normalised fibre length (OpenSim's
    ``calcActiveForceLengthMultiplier``; ``width_scale`` = ``active_force_width_scale``)."""
    be, lm, (w,) = _curve_inputs(lm_norm, width_scale)
    x = (lm - 1.0) / w + 1.0
    (b11, b21, b31, b41), (b12, b22, b32, b42), (b13, b23, b33, b43) = ACTIVE_FORCE_LENGTH_COEFFICIENTS
    return (_gaussian_like(x, b11, b21, b31, b41, be) + _gaussian_like(x, b12, b22, b32, b42, be)
            + _gaussian_like(x, b13, b23, b33, b43, be))


def passive_force_length(lm_norm: Any, strain_at_one_norm_force: Any = 0.6) -> Any:
    """Passive force-length multiplier f_PE, zero at l~ = 0.2 and 1 at l~ = 1 + e0 (OpenSim's
    ``calcPassiveForceMultiplier``; e0 = ``passive_fiber_strain_at_one_norm_force``)."""
    be, lm, (e0,) = _curve_inputs(lm_norm, strain_at_one_norm_force)
    offset = be.exp(KPE * (MIN_NORMALIZED_FIBER_LENGTH - 1.0) / e0)
    denom = math.exp(KPE) - offset
    return (be.exp(KPE * (lm - 1.0) / e0) - offset) / denom


def force_velocity(vm_norm: Any) -> Any:
    """Force-velocity multiplier f_V at normalised fibre velocity (v / (v_max l_opt), negative
    shortening); f_V(-1) = 0, f_V(0) = 1 (OpenSim's ``calcForceVelocityMultiplier``)."""
    be, v, _ = _curve_inputs(vm_norm)
    d1, d2, d3, d4 = FORCE_VELOCITY_COEFFICIENTS
    temp = d2 * v + d3
    return d1 * be.log(temp + be.sqrt(temp**2 + 1.0)) + d4


def force_velocity_inverse(f: Any) -> Any:
    """Normalised fibre velocity at force-velocity multiplier ``f`` (OpenSim's
    ``calcForceVelocityInverseCurve``)."""
    be, fv, _ = _curve_inputs(f)
    d1, d2, d3, d4 = FORCE_VELOCITY_COEFFICIENTS
    return (be.sinh(1.0 / d1 * (fv - d4)) - d3) / d2


def tendon_stiffness_parameter(strain_at_one_norm_force: Any = 0.049) -> Any:
    """kT of the tendon curve such that f_T(1 + strain) = 1: log((1 + c3) / c1) / (1 + strain - c2)."""
    c1, c2, c3 = TENDON_COEFFICIENTS
    return math.log((1.0 + c3) / c1) / (1.0 + np.asarray(strain_at_one_norm_force, dtype=float) - c2)


def _kt(strain: Any, be: Any) -> Any:
    if is_casadi(strain):
        c1, c2, c3 = TENDON_COEFFICIENTS
        return math.log((1.0 + c3) / c1) / (1.0 + strain - c2)
    kt = tendon_stiffness_parameter(strain)
    return be.param(kt) if np.ndim(kt) else float(kt)


def tendon_force_length(lt_norm: Any, strain_at_one_norm_force: Any = 0.049) -> Any:
    """Normalised tendon force f_T at normalised tendon length (OpenSim's
    ``calcTendonForceMultiplier``): c1 exp(kT (l~ - c2)) - c3, f_T(1) = 0."""
    be, lt, _ = _curve_inputs(lt_norm, strain_at_one_norm_force)
    c1, c2, c3 = TENDON_COEFFICIENTS
    return c1 * be.exp(_kt(strain_at_one_norm_force, be) * (lt - c2)) - c3


def tendon_force_length_derivative(lt_norm: Any, strain_at_one_norm_force: Any = 0.049) -> Any:
    """d f_T / d l~_T (OpenSim's ``calcTendonForceMultiplierDerivative``)."""
    be, lt, _ = _curve_inputs(lt_norm, strain_at_one_norm_force)
    c1, c2, _ = TENDON_COEFFICIENTS
    kt = _kt(strain_at_one_norm_force, be)
    return c1 * kt * be.exp(kt * (lt - c2))


def tendon_force_length_inverse(f: Any, strain_at_one_norm_force: Any = 0.049) -> Any:
    """Normalised tendon length at normalised tendon force (OpenSim's
    ``calcTendonForceLengthInverseCurve``): log((f + c3) / c1) / kT + c2."""
    be, ft, _ = _curve_inputs(f, strain_at_one_norm_force)
    c1, c2, c3 = TENDON_COEFFICIENTS
    return be.log((1.0 / c1) * (ft + c3)) / _kt(strain_at_one_norm_force, be) + c2


def activation_dynamics(excitation: Any, activation: Any, tau_act: Any, tau_deact: Any,
                        smoothing: Any = 10.0) -> Any:
    """da/dt of De Groote et al. (2016) / OpenSim's DeGrooteFregly2016Muscle:
    ``[(f + 0.5) / (tau_a z) + (0.5 - f) z / tau_d] (e - a)``, f = 0.5 tanh(b (e - a)),
    z = 0.5 + 1.5 a, b = ``smoothing``. For b (e - a) >> 1 this is (e - a) / (tau_a z); for
    b (e - a) << -1, (e - a) z / tau_d. OpenSim's default b is 0.1 (see the module docstring)."""
    be = backend_of(excitation, activation, tau_act, tau_deact, smoothing)
    e, a = be.value(excitation), be.value(activation)
    ta, td, b = (p if is_casadi(p) else (be.param(p) if np.ndim(p) else float(p))
                 for p in (tau_act, tau_deact, smoothing))
    z = 0.5 + 1.5 * a
    f = 0.5 * be.tanh(b * (e - a))
    return (1.0 / (ta * z) * (f + 0.5) + z / td * (-f + 0.5)) * (e - a)


# --------------------------------------------------------------------------------------------
# muscle parameters
# --------------------------------------------------------------------------------------------

_ARRAY_FIELDS = ("max_isometric_force", "optimal_fiber_length", "tendon_slack_length",
                 "pennation_angle_at_optimal", "max_contraction_velocity", "activation_time_constant",
                 "deactivation_time_constant") + _FLOAT_PROPERTIES


@dataclass(frozen=True, eq=False)
class MuscleSet:
    """Per-muscle parameters (1-D float arrays in ``names`` order, SI) of DeGrooteFregly2016
    muscles. Build with :meth:`from_parameters` (a :func:`read_muscle_parameters` table) or
    :meth:`from_osim` (which also reads the DeGroote-specific properties of the file)."""

    names: tuple[str, ...]
    max_isometric_force: np.ndarray
    optimal_fiber_length: np.ndarray
    tendon_slack_length: np.ndarray
    pennation_angle_at_optimal: np.ndarray
    max_contraction_velocity: np.ndarray  # optimal fibre lengths per second
    activation_time_constant: np.ndarray
    deactivation_time_constant: np.ndarray
    fiber_damping: np.ndarray
    active_force_width_scale: np.ndarray
    passive_fiber_strain_at_one_norm_force: np.ndarray
    tendon_strain_at_one_norm_force: np.ndarray
    activation_dynamics_smoothing: np.ndarray
    ignore_passive_fiber_force: np.ndarray = field(default=None)  # type: ignore[assignment]
    ignore_tendon_compliance: np.ndarray = field(default=None)  # type: ignore[assignment]

    def __post_init__(self) -> None:
        n = len(self.names)
        object.__setattr__(self, "names", tuple(str(s) for s in self.names))
        for name in _ARRAY_FIELDS:
            value = np.broadcast_to(np.asarray(getattr(self, name), dtype=float), (n,)).copy()
            value.setflags(write=False)
            object.__setattr__(self, name, value)
        for name in _BOOL_PROPERTIES:
            raw = getattr(self, name)
            value = np.broadcast_to(np.asarray(False if raw is None else raw, dtype=bool), (n,)).copy()
            value.setflags(write=False)
            object.__setattr__(self, name, value)
        self._validate()

    def _validate(self) -> None:
        def bad(name: str, ok: np.ndarray, what: str) -> None:
            wrong = [f"{m}={v!r}" for m, v, good in zip(self.names, getattr(self, name), ok) if not good]
            if wrong:
                raise ModelError(f"DeGrooteFregly2016Muscle {name} must be {what}: " + ", ".join(wrong))

        for name in ("max_isometric_force", "optimal_fiber_length", "tendon_slack_length",
                     "max_contraction_velocity", "passive_fiber_strain_at_one_norm_force",
                     "tendon_strain_at_one_norm_force", "activation_dynamics_smoothing"):
            value = getattr(self, name)
            bad(name, np.isfinite(value) & (value > 0), "finite and > 0")
        alpha = self.pennation_angle_at_optimal
        bad("pennation_angle_at_optimal", (alpha >= 0) & (alpha < math.pi / 2), "in [0, pi/2)")
        bad("fiber_damping", np.isfinite(self.fiber_damping) & (self.fiber_damping >= 0), "finite and >= 0")
        w = self.active_force_width_scale
        bad("active_force_width_scale", np.isfinite(w) & (w >= 1), "finite and >= 1")
        for name in ("activation_time_constant", "deactivation_time_constant"):
            value = getattr(self, name)  # NaN allowed: a type without activation dynamics
            bad(name, np.isnan(value) | (value > 0), "> 0 (or NaN where not used)")

    # ---- constructors -------------------------------------------------------------------
    @classmethod
    def from_parameters(cls, table: pd.DataFrame, muscles: Sequence[str] | None = None,
                        **overrides: Any) -> MuscleSet:
        """From a :func:`gaitflow.muscles.parameters.read_muscle_parameters` table (rows of
        ``muscles`` in that order; all rows by default).

        The DeGroote-specific properties (``fiber_damping``, ``active_force_width_scale``,
        ``passive_fiber_strain_at_one_norm_force``, ``tendon_strain_at_one_norm_force``,
        ``activation_dynamics_smoothing``, ``ignore_passive_fiber_force``,
        ``ignore_tendon_compliance``) come from ``overrides`` (a scalar, a per-muscle
        sequence or a {muscle: value} mapping), else from a column of that name, else
        OpenSim's defaults (:data:`OPENSIM_DEFAULTS`; e.g. no fibre damping). A
        read_muscle_parameters table has none of these columns: use :meth:`from_osim` to
        take them from the model file (2D_gait.osim sets fiber_damping = 0.01).
        """
        if "muscle" not in table.columns:
            raise DataError("muscle parameter table has no 'muscle' column", column="muscle")
        known = set(_ARRAY_FIELDS) | set(_BOOL_PROPERTIES)
        unknown = sorted(set(overrides) - known)
        if unknown:
            raise TypeError(f"unknown MuscleSet properties: {unknown}")
        names = list(table["muscle"]) if muscles is None else list(muscles)
        index = {m: i for i, m in enumerate(table["muscle"])}
        missing = [m for m in names if m not in index]
        if missing:
            source = table.attrs.get("source")
            raise ModelError(f"muscles not in the parameter table{f' of {source}' if source else ''}: {missing}")
        rows = table.iloc[[index[m] for m in names]]
        values: dict[str, Any] = {}
        for name in _ARRAY_FIELDS + _BOOL_PROPERTIES:
            if name in overrides:
                value = overrides[name]
                if isinstance(value, Mapping):
                    value = [value[m] for m in names]
            elif name in rows.columns:
                value = rows[name].to_numpy()
            elif name in OPENSIM_DEFAULTS:
                value = OPENSIM_DEFAULTS[name]
            else:
                raise DataError(f"muscle parameter table has no column {name!r}", column=name)
            values[name] = value
        return cls(names=tuple(names), **values)

    @classmethod
    def from_osim(cls, osim_path: str | os.PathLike[str], muscles: Sequence[str] | None = None,
                  **overrides: Any) -> MuscleSet:
        """From an .osim file: :func:`read_muscle_parameters` plus the file's DeGroote-specific
        properties (:func:`read_degroote_properties`, OpenSim's defaults where absent)."""
        from gaitflow.muscles.parameters import read_muscle_parameters

        table = read_muscle_parameters(osim_path)
        props = read_degroote_properties(osim_path)
        merged = table.merge(props, on="muscle", how="left", validate="one_to_one")
        merged.attrs = dict(table.attrs)
        return cls.from_parameters(merged, muscles, **overrides)

    # ---- helpers ------------------------------------------------------------------------
    def __len__(self) -> int:
        return len(self.names)

    def subset(self, muscles: Sequence[str]) -> MuscleSet:
        """The muscles ``muscles``, in that order."""
        index = {m: i for i, m in enumerate(self.names)}
        missing = [m for m in muscles if m not in index]
        if missing:
            raise ModelError(f"muscles not in the MuscleSet: {missing}")
        rows = [index[m] for m in muscles]
        return replace(self, names=tuple(muscles),
                       **{f.name: getattr(self, f.name)[rows] for f in fields(self) if f.name != "names"})

    @property
    def fiber_width(self) -> np.ndarray:
        """Constant muscle thickness l_opt sin(alpha_opt) (m)."""
        return self.optimal_fiber_length * np.sin(self.pennation_angle_at_optimal)

    @property
    def max_fiber_velocity(self) -> np.ndarray:
        """v_max l_opt (m/s)."""
        return self.max_contraction_velocity * self.optimal_fiber_length

    @property
    def tendon_stiffness_parameter(self) -> np.ndarray:
        """kT of each muscle's tendon curve."""
        return np.asarray(tendon_stiffness_parameter(self.tendon_strain_at_one_norm_force))

    def to_frame(self) -> pd.DataFrame:
        data: dict[str, Any] = {"muscle": list(self.names)}
        for f in fields(self):
            if f.name != "names":
                data[f.name] = getattr(self, f.name)
        return pd.DataFrame(data)

    def activation_dynamics(self, excitation: Any, activation: Any) -> Any:
        """da/dt with these muscles' time constants and smoothing."""
        return activation_dynamics(excitation, activation, self.activation_time_constant,
                                   self.deactivation_time_constant, self.activation_dynamics_smoothing)


def read_degroote_properties(osim_path: str | os.PathLike[str]) -> pd.DataFrame:
    """The DeGrooteFregly2016Muscle-specific properties of every muscle of an .osim file (one
    row per muscle, columns ``muscle`` + :data:`OPENSIM_DEFAULTS` keys). A property the muscle
    does not give takes its type's ``<defaults>`` template value, else OpenSim's default;
    muscles of other types get OpenSim's DeGroote defaults (their own
    ``ignore_tendon_compliance``). Raises :class:`DataError` for a value that is not a number
    or a boolean."""
    from gaitflow.io.files import parse_xml, xml_text
    from gaitflow.muscles.muscle_set import osim_muscles

    path = Path(osim_path)
    model = parse_xml(path, "Model", "an OpenSim model file")
    rows = []
    for muscle in osim_muscles(model):
        name, kind, sources = muscle.name, muscle.kind, muscle.sources
        row: dict[str, Any] = {"muscle": name}
        for tag, default in OPENSIM_DEFAULTS.items():
            if kind != "DeGrooteFregly2016Muscle" and tag != "ignore_tendon_compliance":
                row[tag] = default
                continue
            text = next((xml_text(s.find(tag)) for s in sources if s is not None and xml_text(s.find(tag))), "")
            if not text:
                row[tag] = default
            elif tag in _BOOL_PROPERTIES:
                if text.lower() not in ("true", "false"):
                    raise DataError(f"muscle {name!r}: <{tag}> is not true/false: {text!r}", path=path)
                row[tag] = text.lower() == "true"
            elif tag in _FLOAT_PROPERTIES:
                try:
                    row[tag] = float(text)
                except ValueError as exc:
                    raise DataError(f"muscle {name!r}: <{tag}> is not a number: {text!r}", path=path) from exc
            else:
                row[tag] = text
        rows.append(row)
    table = pd.DataFrame(rows, columns=["muscle", *OPENSIM_DEFAULTS])
    table.attrs["source"] = str(path)
    return table


# --------------------------------------------------------------------------------------------
# musculotendon
# --------------------------------------------------------------------------------------------


def _p(params: MuscleSet, be: Any) -> dict[str, Any]:
    """The parameters a force computation needs, as backend values."""
    if not isinstance(params, MuscleSet):
        raise TypeError(f"params must be a MuscleSet, got {type(params).__name__}")
    w = params.fiber_width
    return {
        "fmax": be.param(params.max_isometric_force),
        "lopt": be.param(params.optimal_fiber_length),
        "lts": be.param(params.tendon_slack_length),
        "w": be.param(w),
        "w2": be.param(w**2),
        "vmax": be.param(params.max_fiber_velocity),
        "damping": be.param(params.fiber_damping),
        "scale": be.param(params.active_force_width_scale),
        "e0": be.param(params.passive_fiber_strain_at_one_norm_force),
        "kt": be.param(params.tendon_stiffness_parameter),
        "passive_on": be.param(1.0 - params.ignore_passive_fiber_force.astype(float)),
    }


def _lengths(lmt: Any, lt_norm: Any, p: dict[str, Any], be: Any) -> dict[str, Any]:
    """MuscleLengthInfo of OpenSim for a given normalised tendon length."""
    lt = p["lts"] * lt_norm
    l_along = lmt - lt
    lm = be.sqrt(l_along**2 + p["w2"])
    lm_norm = lm / p["lopt"]
    cos_alpha = l_along / lm
    sin_alpha = p["w"] / lm
    fl = active_force_length(lm_norm, p["scale"])
    fpe = passive_force_length(lm_norm, p["e0"]) * p["passive_on"]
    return {"tendon_length": lt, "normalized_tendon_length": lt_norm, "fiber_length_along_tendon": l_along,
            "fiber_length": lm, "normalized_fiber_length": lm_norm, "cos_pennation": cos_alpha,
            "pennation": be.asin(sin_alpha), "active_force_length": fl, "passive_force_length": fpe}


def _forces(activation: Any, info: dict[str, Any], vm_norm: Any, fv: Any, p: dict[str, Any]) -> dict[str, Any]:
    active = p["fmax"] * (activation * info["active_force_length"] * fv)
    elastic = p["fmax"] * info["passive_force_length"]
    damping = p["fmax"] * p["damping"] * vm_norm
    fiber = active + elastic + damping
    return {"active": active, "passive_elastic": elastic, "damping": damping, "passive": elastic + damping,
            "fiber_force": fiber, "fiber_force_along_tendon": fiber * info["cos_pennation"],
            "normalized_fiber_velocity": vm_norm, "force_velocity": fv}


def rigid_tendon_force(activation: Any, lmt: Any, vmt: Any, params: MuscleSet) -> dict[str, Any]:
    """Forces of rigid-tendon muscles (l_T = l_Ts, OpenSim's ``ignore_tendon_compliance``) at
    activation, musculotendon length ``lmt`` (m) and lengthening speed ``vmt`` (m/s).

    Returns a dict: ``tendon_force`` (N; OpenSim's actuation), ``fiber_length`` (m),
    ``fiber_velocity`` (m/s), ``pennation`` (rad), ``active`` (active fibre force
    F_max a f_L f_V, N, along the fibre), ``passive`` (elastic + damping fibre force, N, along
    the fibre; OpenSim's getPassiveFiberForce), and ``passive_elastic``, ``damping``,
    ``fiber_force``, ``fiber_force_along_tendon``, ``normalized_tendon_force``,
    ``normalized_fiber_length``, ``normalized_fiber_velocity``, ``cos_pennation``,
    ``active_force_length``, ``passive_force_length``, ``force_velocity``, ``tendon_length``.
    """
    be = backend_of(activation, lmt, vmt)
    a, lmt, vmt = be.value(activation), be.value(lmt), be.value(vmt)
    p = _p(params, be)
    info = _lengths(lmt, 1.0, p, be)
    vm = vmt * info["cos_pennation"]  # the tendon does not stretch: v_along = v_MT
    vm_norm = vm / p["vmax"]
    out = {**info, **_forces(a, info, vm_norm, force_velocity(vm_norm), p)}
    out["fiber_velocity"] = vm
    out["tendon_force"] = out["fiber_force_along_tendon"]
    out["normalized_tendon_force"] = out["tendon_force"] / p["fmax"]
    return out


def force_bounds(lmt: Any, vmt: Any, params: MuscleSet) -> tuple[Any, Any]:
    """(f_min, f_max): rigid-tendon tendon forces (N) at activation 0 (passive elastic +
    damping only) and 1, at musculotendon length and lengthening speed. The tendon force is
    affine in activation: F(a) = f_min + a (f_max - f_min)."""
    lo = rigid_tendon_force(0.0, lmt, vmt, params)
    fmax = _p(params, backend_of(lmt, vmt))["fmax"]
    active_along = fmax * (lo["active_force_length"] * lo["force_velocity"]) * lo["cos_pennation"]
    return lo["tendon_force"], lo["tendon_force"] + active_along


def compliant_tendon_force(activation: Any, lmt: Any, normalized_tendon_force: Any, params: MuscleSet, *,
                           vmt: Any, normalized_tendon_force_derivative: Any = None,
                           mode: str = "implicit") -> dict[str, Any]:
    """Compliant-tendon muscles with the normalised tendon force f~_T as state, as Moco.

    ``mode="implicit"``: ``normalized_tendon_force_derivative`` (df~_T/dt, 1/s) is given (a
    control of the OCP); the tendon velocity follows from it and the fibre velocity from
    ``vmt``; ``residual`` = f~_T - F_M cos(alpha) / F_max must be driven to 0 (OpenSim 4.6's
    ``calcEquilibriumResidual``, also normalised by F_max).

    ``mode="explicit"``: f_V is solved from the equilibrium (without damping, as OpenSim),
    giving the fibre velocity and ``normalized_tendon_force_derivative`` (the state
    derivative); ``residual`` is then the damping force along the tendon / F_max (0 without
    damping). Requires activation > 0 and f_L > 0.

    Returns the keys of :func:`rigid_tendon_force` (``tendon_force`` = F_max f~_T) plus
    ``residual``, ``normalized_tendon_force_derivative``, ``tendon_velocity`` (m/s) and
    ``normalized_tendon_length``. The tendon is compliant whatever ``params.
    ignore_tendon_compliance`` says (that flag only records the model file's choice).
    """
    if mode not in ("implicit", "explicit"):
        raise ValueError(f"mode must be 'implicit' or 'explicit', got {mode!r}")
    if mode == "implicit" and normalized_tendon_force_derivative is None:
        raise ValueError("implicit mode needs normalized_tendon_force_derivative")
    dft_in = 0.0 if normalized_tendon_force_derivative is None else normalized_tendon_force_derivative
    be = backend_of(activation, lmt, normalized_tendon_force, vmt, dft_in)
    a, lmt, ft, vmt = (be.value(x) for x in (activation, lmt, normalized_tendon_force, vmt))
    p = _p(params, be)
    c1, c2, c3 = TENDON_COEFFICIENTS
    lt_norm = be.log((1.0 / c1) * (ft + c3)) / p["kt"] + c2
    info = _lengths(lmt, lt_norm, p, be)
    cos_alpha = info["cos_pennation"]
    slope = c1 * p["kt"] * be.exp(p["kt"] * (lt_norm - c2))  # d f_T / d l~_T
    if mode == "implicit":
        dft = be.value(dft_in)
        vt = p["lts"] * (dft / slope)
        vm = (vmt - vt) * cos_alpha
        vm_norm = vm / p["vmax"]
        fv = force_velocity(vm_norm)
    else:
        fv = (ft / cos_alpha - info["passive_force_length"]) / (a * info["active_force_length"])
        vm_norm = force_velocity_inverse(fv)
        vm = vm_norm * p["vmax"]
        vt = vmt - vm / cos_alpha
        dft = vt / p["lts"] * slope
    out = {**info, **_forces(a, info, vm_norm, fv, p)}
    out["fiber_velocity"] = vm
    out["tendon_velocity"] = vt
    out["tendon_force"] = p["fmax"] * ft
    out["normalized_tendon_force"] = ft
    out["normalized_tendon_force_derivative"] = dft
    out["residual"] = ft - out["fiber_force_along_tendon"] / p["fmax"]
    return out


def equilibrium_residual(activation: Any, lmt: Any, vmt: Any, normalized_tendon_force: Any,
                         normalized_tendon_force_derivative: Any, params: MuscleSet) -> Any:
    """Normalised muscle-tendon equilibrium residual of the implicit formulation:
    f~_T - (a f_L f_V + f_PE + d v~_M) cos(alpha) (OpenSim 4.6's calcEquilibriumResidual)."""
    return compliant_tendon_force(activation, lmt, normalized_tendon_force, params, vmt=vmt,
                                  normalized_tendon_force_derivative=normalized_tendon_force_derivative,
                                  mode="implicit")["residual"]


def explicit_tendon_force_derivative(activation: Any, lmt: Any, vmt: Any, normalized_tendon_force: Any,
                                     params: MuscleSet) -> Any:
    """df~_T/dt of the explicit formulation (OpenSim's explicit tendon compliance dynamics)."""
    return compliant_tendon_force(activation, lmt, normalized_tendon_force, params, vmt=vmt,
                                  mode="explicit")["normalized_tendon_force_derivative"]


def equilibrium_normalized_tendon_force(activation: Any, lmt: Any, params: MuscleSet, vmt: Any = 0.0,
                                        normalized_tendon_force_derivative: Any = 0.0,
                                        max_iterations: int = 200) -> np.ndarray:
    """Normalised tendon force solving the implicit equilibrium (numpy), as OpenSim's
    ``computeInitialFiberEquilibrium`` (which uses df~_T/dt = 0 and the state's v_MT):
    bisection on [0, 5], here to machine precision, vectorised over muscles and frames.

    Raises :class:`SolverError` naming the muscles whose residual has the same sign at both
    ends of [0, 5] (no equilibrium there; OpenSim throws as well)."""
    if any(is_casadi(x) for x in (activation, lmt, vmt, normalized_tendon_force_derivative)):
        raise TypeError("equilibrium_normalized_tendon_force is numeric: use equilibrium_residual as a "
                        "constraint in a CasADi problem")
    shape = np.broadcast_shapes(np.shape(activation), np.shape(lmt), np.shape(vmt),
                                np.shape(normalized_tendon_force_derivative), (len(params),))
    args = [np.broadcast_to(np.asarray(x, float), shape)
            for x in (activation, lmt, vmt, normalized_tendon_force_derivative)]

    def residual(ft: np.ndarray) -> np.ndarray:
        return np.broadcast_to(equilibrium_residual(args[0], args[1], args[2], ft, args[3], params), shape)

    lo = np.full(shape, MIN_NORMALIZED_TENDON_FORCE)
    hi = np.full(shape, MAX_NORMALIZED_TENDON_FORCE)
    r_lo, r_hi = residual(lo), residual(hi)
    same = np.sign(r_lo) == np.sign(r_hi)
    if np.any(same):
        bad = sorted({params.names[j] for j in np.nonzero(np.broadcast_to(same, shape))[-1]})
        raise SolverError(f"no muscle-tendon equilibrium with normalised tendon force in [0, 5] for {bad}")
    rising = r_hi > r_lo  # residual sign at hi is +: keep r(lo) < 0 < r(hi) in that orientation
    for _ in range(max_iterations):
        mid = 0.5 * (lo + hi)
        r_mid = residual(mid)
        go_hi = (r_mid < 0) == rising  # root lies above mid
        lo = np.where(go_hi, mid, lo)
        hi = np.where(go_hi, hi, mid)
        if np.all(hi - lo <= 4 * np.finfo(float).eps * np.maximum(1.0, np.abs(mid))):
            break
    mid = 0.5 * (lo + hi)
    return mid if mid.ndim else float(mid)
