"""DeGrooteFregly2016 muscle (gaitflow.muscles.degroote) against OpenSim 4.6 and hand values.

OpenSim runs in a child process (tests/opensim_ref.py: degroote_*), see tests/conftest.py.
"""

from __future__ import annotations

import math
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from gaitflow.errors import ModelError, SolverError
from gaitflow.muscles import degroote as dg
from gaitflow.muscles.parameters import read_muscle_parameters

ROOT = Path(__file__).resolve().parents[3]
MODEL = ROOT / "data" / "opensim_moco_2d_walking" / "2D_gait.osim"
N = 200


@pytest.fixture(scope="module")
def muscles() -> dg.MuscleSet:
    return dg.MuscleSet.from_osim(MODEL)


def _poses(seed: int, n: int, speed: float) -> list[dict]:
    """Random 2D_gait poses within the joints' ranges, speeds U(-speed, speed) rad/s."""
    rng = np.random.default_rng(seed)
    ranges = {"pelvis_tilt": (-0.2, 0.2), "pelvis_tx": (0.0, 1.0), "pelvis_ty": (0.9, 1.0),
              "hip_flexion_l": (-0.5, 1.0), "hip_flexion_r": (-0.5, 1.0), "knee_angle_l": (-1.4, 0.0),
              "knee_angle_r": (-1.4, 0.0), "ankle_angle_l": (-0.5, 0.4), "ankle_angle_r": (-0.5, 0.4),
              "lumbar": (-0.3, 0.1)}
    return [{"values": {c: float(rng.uniform(*r)) for c, r in ranges.items()},
             "speeds": {c: float(rng.uniform(-speed, speed)) for c in ranges}} for _ in range(n)]


def _by_muscle(values: dict, names: tuple[str, ...]) -> np.ndarray:
    """{muscle: array over states} -> (n_states, n_muscles)."""
    return np.column_stack([values[n] for n in names])


def _close(mine, ref, rtol: float) -> None:
    """|mine - ref| <= rtol (|ref| + 1) elementwise (relative, absolute near 0; NaN fails)."""
    mine, ref = np.broadcast_arrays(np.asarray(mine, float), np.asarray(ref, float))
    err = np.abs(mine - ref) / (np.abs(ref) + 1.0)
    assert np.all(err <= rtol), f"max error {np.nanmax(err):.3g} (NaN: {np.isnan(err).any()})"


# --------------------------------------------------------------------------------------------
# curves
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("width, e0, et", [(1.0, 0.6, 0.049), (1.5, 0.45, 0.06)])
def test_curves_match_opensim(opensim_ref, width, e0, et):
    """The six curves (and the tendon slope) equal OpenSim's calc* methods at 200 points, 1e-12."""
    lm = np.linspace(0.2, 1.8, N)
    vm = np.linspace(-1.0, 1.0, N)
    fv = np.linspace(0.0, 1.79, N)
    lt = np.linspace(0.95, 1.0 + 1.5 * et, N)
    ft = np.linspace(0.0, 5.0, N)
    ref = opensim_ref("degroote_curves", lm_norm=lm.tolist(), vm_norm=vm.tolist(), fv=fv.tolist(),
                      lt_norm=lt.tolist(), ft=ft.tolist(), width_scale=width, passive_strain=e0, tendon_strain=et)
    _close(dg.active_force_length(lm, width), ref["active_force_length"], 1e-12)
    _close(dg.passive_force_length(lm, e0), ref["passive_force_length"], 1e-12)
    _close(dg.force_velocity(vm), ref["force_velocity"], 1e-12)
    _close(dg.force_velocity_inverse(fv), ref["force_velocity_inverse"], 1e-12)
    _close(dg.tendon_force_length(lt, et), ref["tendon_force_length"], 1e-12)
    _close(dg.tendon_force_length_derivative(lt, et), ref["tendon_force_length_derivative"], 1e-12)
    _close(dg.tendon_force_length_inverse(ft, et), ref["tendon_force_length_inverse"], 1e-12)
    assert ref["min_normalized_fiber_length"] == dg.MIN_NORMALIZED_FIBER_LENGTH
    assert ref["max_normalized_tendon_force"] == dg.MAX_NORMALIZED_TENDON_FORCE


def test_curves_published_values():
    """Key points of the curves, from the formulas (De Groote et al. 2016 as OpenSim modifies them):

    - f_L(1) = b11 exp(-0.5 (1 - b21)^2 / (b31 + b41)^2) + b12 exp(...) + 0.1 = 1: OpenSim chose b11
      for that; f_L is the curve's maximum region (f_L(0.5) and f_L(1.5) well below 1).
    - f_V(0) = d1 asinh(d3) + d4 = 1 and f_V(-1) = d1 asinh(-d2 + d3) + d4 = 0 (d1, d4 re-solved by
      OpenSim); f_V(1) = d1 asinh(d2 + d3) + d4 = 1.794 (the header's range [0, 1.794]);
      f_V^-1(f_V(v)) = v.
    - f_PE(0.2) = 0 (shifted curve), f_PE(1 + e0) = (e^kPE - o) / (e^kPE - o) = 1, and
      f_PE(1) = (1 - o) / (e^4 - o) with o = e^{4 (0.2 - 1) / 0.6} = e^{-16/3}: 0.018229.
    - f_T(1) = c1 e^0 - c3 = 0 (c1 = c3 = 0.2), f_T(1 + 0.049) = 1 with
      kT = ln(1.2 / 0.2) / 0.049 = 36.5665 (the paper's kT = 35 for its c2 = 0.995, c3 = 0.25);
      f_T^-1(1) = 1.049.
    """
    assert dg.active_force_length(1.0) == pytest.approx(1.0, abs=1e-15)
    assert dg.active_force_length(0.5) < 0.3 and dg.active_force_length(1.5) < 0.3
    assert dg.force_velocity(0.0) == pytest.approx(1.0, abs=1e-15)
    assert dg.force_velocity(-1.0) == pytest.approx(0.0, abs=1e-15)
    assert dg.force_velocity(1.0) == pytest.approx(1.794, abs=5e-4)
    v = np.linspace(-1, 1, 21)
    np.testing.assert_allclose(dg.force_velocity_inverse(dg.force_velocity(v)), v, atol=1e-13)
    assert dg.passive_force_length(0.2) == pytest.approx(0.0, abs=1e-15)
    assert dg.passive_force_length(1.6) == pytest.approx(1.0, rel=1e-14)
    o = math.exp(-16 / 3)
    assert dg.passive_force_length(1.0) == pytest.approx((1 - o) / (math.exp(4) - o), rel=1e-14)
    assert dg.passive_force_length(1.0) == pytest.approx(0.018229, abs=1e-6)
    assert dg.passive_force_length(1.5, 0.5) == pytest.approx(1.0, rel=1e-14)
    assert dg.tendon_force_length(1.0) == pytest.approx(0.0, abs=1e-15)
    assert dg.tendon_force_length(1.049) == pytest.approx(1.0, rel=1e-13)
    assert dg.tendon_force_length(1.07, 0.07) == pytest.approx(1.0, rel=1e-13)
    assert dg.tendon_stiffness_parameter() == pytest.approx(math.log(6) / 0.049, rel=1e-15)
    assert dg.tendon_stiffness_parameter() == pytest.approx(36.5665, abs=1e-4)
    assert dg.tendon_force_length_inverse(1.0) == pytest.approx(1.049, rel=1e-14)
    assert dg.tendon_force_length_inverse(0.0) == pytest.approx(1.0, abs=1e-15)


# --------------------------------------------------------------------------------------------
# parameters
# --------------------------------------------------------------------------------------------


def test_muscle_set_from_osim_and_parameters(muscles):
    """from_osim reads the DeGroote properties of 2D_gait.osim; from_parameters takes OpenSim's
    defaults where a column is missing; subset keeps the order; bad names/values are ModelErrors."""
    table = read_muscle_parameters(MODEL)
    assert muscles.names == tuple(table["muscle"])
    np.testing.assert_array_equal(muscles.max_isometric_force, table["max_isometric_force"])
    np.testing.assert_array_equal(muscles.fiber_damping, 0.01)
    np.testing.assert_array_equal(muscles.tendon_strain_at_one_norm_force, 0.049)
    np.testing.assert_array_equal(muscles.activation_dynamics_smoothing, 0.1)  # absent: OpenSim's default
    assert muscles.ignore_tendon_compliance.all() and not muscles.ignore_passive_fiber_force.any()
    plain = dg.MuscleSet.from_parameters(table, ["soleus_r", "hamstrings_l"])
    assert plain.names == ("soleus_r", "hamstrings_l")
    np.testing.assert_array_equal(plain.fiber_damping, 0.0)
    picked = muscles.subset(["soleus_r", "hamstrings_l"])
    np.testing.assert_array_equal(plain.optimal_fiber_length, picked.optimal_fiber_length)
    over = dg.MuscleSet.from_parameters(table, fiber_damping={n: 0.02 for n in table["muscle"]},
                                        activation_dynamics_smoothing=10.0)
    np.testing.assert_array_equal(over.fiber_damping, 0.02)
    np.testing.assert_array_equal(over.activation_dynamics_smoothing, 10.0)
    sol = muscles.subset(["soleus_r"])
    assert sol.fiber_width[0] == pytest.approx(0.048171 * math.sin(0.436332), rel=1e-5)
    assert sol.max_fiber_velocity[0] == pytest.approx(10 * sol.optimal_fiber_length[0])
    with pytest.raises(ModelError, match="nope"):
        dg.MuscleSet.from_parameters(table, ["nope"])
    with pytest.raises(ModelError, match="active_force_width_scale"):
        dg.MuscleSet.from_parameters(table, active_force_width_scale=0.5)
    with pytest.raises(ModelError, match="pennation"):
        dg.MuscleSet.from_parameters(table.assign(pennation_angle_at_optimal=2.0))


# --------------------------------------------------------------------------------------------
# rigid tendon
# --------------------------------------------------------------------------------------------


def test_rigid_tendon_matches_opensim(opensim_ref, muscles):
    """2D_gait.osim muscles (rigid tendons, fiber_damping 0.01, pennation up to 25 deg) at random
    poses, speeds and activations: tendon force, fibre length/velocity, pennation and the active
    and passive fibre forces from OpenSim's l_MT and v_MT agree to 1e-12 relative (the brief
    asked 1e-9; they agree to a few ulp)."""
    states = _poses(1, 8, 3.0)
    rng = np.random.default_rng(2)
    acts = [{n: float(rng.uniform(0.01, 1.0)) for n in muscles.names} for _ in states]
    ref = opensim_ref("degroote_rigid", model=str(MODEL), states=states, activations=acts)
    lmt = _by_muscle(ref["length"], muscles.names)
    vmt = _by_muscle(ref["lengthening_speed"], muscles.names)
    a = np.array([[s[n] for n in muscles.names] for s in acts])
    assert np.abs(vmt).max() > 0.05  # the fibre velocity, f_V and damping are exercised
    out = dg.rigid_tendon_force(a, lmt, vmt, muscles)
    for mine, key in (("tendon_force", "actuation"), ("tendon_force", "tendon_force"),
                      ("fiber_length", "fiber_length"), ("pennation", "pennation"),
                      ("fiber_velocity", "fiber_velocity"), ("active", "active"), ("passive", "passive"),
                      ("normalized_fiber_length", "normalized_fiber_length"),
                      ("normalized_fiber_velocity", "normalized_fiber_velocity")):
        _close(out[mine], _by_muscle(ref[key], muscles.names), 1e-12)
    lo, hi = dg.force_bounds(lmt, vmt, muscles)
    _close(lo, dg.rigid_tendon_force(0.0, lmt, vmt, muscles)["tendon_force"], 1e-13)
    _close(hi, dg.rigid_tendon_force(1.0, lmt, vmt, muscles)["tendon_force"], 1e-13)
    _close(out["tendon_force"], lo + a * (hi - lo), 1e-12)  # affine in activation
    assert np.all(hi >= lo)


# --------------------------------------------------------------------------------------------
# compliant tendon
# --------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def compliant_ref(opensim_ref, muscles):
    """OpenSim with compliant tendons: 5 poses at rest and 3 moving, activations U(0.2, 1),
    probes f~_T U(0.1, 1), df~_T/dt U(-3, 3) 1/s."""
    states = _poses(3, 5, 0.0) + _poses(4, 3, 2.0)
    rng = np.random.default_rng(5)
    acts = [{n: float(rng.uniform(0.2, 1.0)) for n in muscles.names} for _ in states]
    probes = [{"ft": {n: float(rng.uniform(0.1, 1.0)) for n in muscles.names},
               "dft": {n: float(rng.uniform(-3.0, 3.0)) for n in muscles.names}} for _ in states]
    ref = opensim_ref("degroote_compliant", model=str(MODEL), states=states, activations=acts, probes=probes)
    names = muscles.names
    return {"ref": ref, "a": np.array([[s[n] for n in names] for s in acts]),
            "ft": np.array([[p["ft"][n] for n in names] for p in probes]),
            "dft": np.array([[p["dft"][n] for n in names] for p in probes]),
            "lmt": _by_muscle(ref["length"], names), "vmt": _by_muscle(ref["lengthening_speed"], names),
            "moving": np.array([any(v != 0.0 for v in s["speeds"].values()) for s in states])}


def test_compliant_equilibrium_matches_opensim(compliant_ref, muscles):
    """Solving the implicit equilibrium (df~_T/dt = 0) for f~_T gives OpenSim's
    computeInitialFiberEquilibrium normalised tendon force (1e-9; OpenSim bisects to 1e-10),
    at rest and with the state's musculotendon speed."""
    c = compliant_ref
    ft = dg.equilibrium_normalized_tendon_force(c["a"], c["lmt"], muscles, vmt=c["vmt"])
    ref = _by_muscle(c["ref"]["equilibrium_ft"], muscles.names)
    np.testing.assert_allclose(ft, ref, rtol=0, atol=1e-9)
    tendon_force = _by_muscle(c["ref"]["equilibrium_tendon_force"], muscles.names)
    np.testing.assert_allclose(ft, tendon_force / muscles.max_isometric_force, rtol=0, atol=1e-9)
    assert c["moving"].any() and (~c["moving"]).any()
    residual = dg.equilibrium_residual(c["a"], c["lmt"], c["vmt"], ft, 0.0, muscles)
    assert np.abs(residual).max() < 1e-12


def test_compliant_implicit_residual_and_explicit_derivative_match_opensim(compliant_ref, muscles):
    """At probe values of f~_T and df~_T/dt: the implicit residual equals OpenSim's
    calcEquilibriumResidual (OpenSim 4.6 also normalises it by F_max), and in explicit mode the
    tendon-force derivative and the fibre state equal OpenSim's state derivative and outputs,
    to 1e-12 relative (also where the probe puts the fibre far beyond v_max)."""
    c = compliant_ref
    ref, names = c["ref"], muscles.names
    residual = dg.equilibrium_residual(c["a"], c["lmt"], c["vmt"], c["ft"], c["dft"], muscles)
    _close(residual, _by_muscle(ref["residual"], names), 1e-12)
    out = dg.compliant_tendon_force(c["a"], c["lmt"], c["ft"], muscles, vmt=c["vmt"], mode="explicit")
    _close(out["normalized_tendon_force_derivative"], _by_muscle(ref["explicit_dft"], names), 1e-12)
    for mine, key in (("fiber_length", "fiber_length"), ("fiber_velocity", "fiber_velocity"),
                      ("pennation", "pennation"), ("tendon_force", "tendon_force"), ("active", "active"),
                      ("passive", "passive"), ("tendon_length", "tendon_length")):
        _close(out[mine], _by_muscle(ref[key], names), 1e-12)
    # explicit mode ignores damping in the f_V inversion, as OpenSim: its residual is the damping force
    _close(out["residual"], -out["damping"] * out["cos_pennation"] / muscles.max_isometric_force, 1e-12)
    # implicit mode with explicit mode's derivative reproduces the explicit fibre velocity (no damping)
    undamped = dg.MuscleSet.from_osim(MODEL, fiber_damping=0.0)
    ex = dg.compliant_tendon_force(c["a"], c["lmt"], c["ft"], undamped, vmt=c["vmt"], mode="explicit")
    with np.errstate(over="ignore", divide="ignore"):  # f_V of the saturated entries overflows
        im = dg.compliant_tendon_force(c["a"], c["lmt"], c["ft"], undamped, vmt=c["vmt"], mode="implicit",
                                       normalized_tendon_force_derivative=ex["normalized_tendon_force_derivative"])
    usable = np.abs(ex["normalized_fiber_velocity"]) < 1.0  # where f_V is not saturated
    assert usable.mean() > 0.5
    _close(im["fiber_velocity"][usable], ex["fiber_velocity"][usable], 1e-9)
    assert np.abs(im["residual"][usable]).max() < 1e-10


def test_equilibrium_without_bracket_is_a_solver_error(muscles):
    """A musculotendon shorter than its tendon at zero force has no equilibrium in [0, 5]."""
    with pytest.raises(SolverError, match="soleus_r"):
        dg.equilibrium_normalized_tendon_force(0.5, 0.1 * muscles.tendon_slack_length, muscles)
    with pytest.raises(ValueError, match="derivative"):
        dg.compliant_tendon_force(0.5, 0.4, 0.3, muscles, vmt=0.0)


# --------------------------------------------------------------------------------------------
# activation dynamics
# --------------------------------------------------------------------------------------------


def test_activation_dynamics_hand_values():
    """da/dt = [(f + 0.5) / (tau_a z) + (0.5 - f) z / tau_d] (e - a), f = 0.5 tanh(b (e - a)),
    z = 0.5 + 1.5 a. With b = 10 and |e - a| = 1 the switch is saturated (tanh(10) = 1 - 4e-9):
    e = 1, a = 0: z = 0.5, da/dt = 1 / (0.015 * 0.5) = 133.33 (the activation time constant);
    e = 0, a = 1: z = 2, da/dt = -2 / 0.06 = -33.33 (the deactivation time constant).
    e = a gives 0; b -> 0 blends both rates equally: 0.5 (1 / (tau_a z) + z / tau_d) (e - a)."""
    ta, td = 0.015, 0.060
    assert dg.activation_dynamics(1.0, 0.0, ta, td) == pytest.approx(1 / (ta * 0.5), rel=1e-8)
    assert dg.activation_dynamics(0.0, 1.0, ta, td) == pytest.approx(-2 / td, rel=1e-8)
    assert dg.activation_dynamics(0.3, 0.3, ta, td) == 0.0
    e, a = 0.6, 0.4
    z = 0.5 + 1.5 * a
    assert dg.activation_dynamics(e, a, ta, td, 1e4) == pytest.approx((e - a) / (ta * z), rel=1e-12)
    assert dg.activation_dynamics(a, e, ta, td, 1e4) == pytest.approx((a - e) * (0.5 + 1.5 * e) / td, rel=1e-12)
    assert dg.activation_dynamics(e, a, ta, td, 1e-12) == pytest.approx(0.5 * (1 / (ta * z) + z / td) * (e - a),
                                                                         rel=1e-10)
    f = 0.5 * math.tanh(10 * (e - a))
    assert dg.activation_dynamics(e, a, ta, td) == pytest.approx(
        ((f + 0.5) / (ta * z) + (0.5 - f) * z / td) * (e - a), rel=1e-15)


@pytest.mark.parametrize("smoothing", [0.1, 10.0])
def test_activation_dynamics_matches_opensim(opensim_ref, muscles, smoothing):
    """OpenSim's activation state derivative for random (e, a), with OpenSim's default smoothing
    0.1 and the recommended 10, to 1e-12."""
    rng = np.random.default_rng(7)
    cases = [{"activation": {n: float(rng.uniform(0.01, 1.0)) for n in muscles.names},
              "excitation": {n: float(rng.uniform(0.0, 1.0)) for n in muscles.names}} for _ in range(4)]
    ref = opensim_ref("degroote_activation", model=str(MODEL), smoothing=smoothing, cases=cases)
    a = np.array([[c["activation"][n] for n in muscles.names] for c in cases])
    e = np.array([[c["excitation"][n] for n in muscles.names] for c in cases])
    with_smoothing = dg.MuscleSet.from_osim(MODEL, activation_dynamics_smoothing=smoothing)
    _close(with_smoothing.activation_dynamics(e, a), _by_muscle(ref["derivative"], muscles.names), 1e-12)
    _close(dg.activation_dynamics(e, a, muscles.activation_time_constant, muscles.deactivation_time_constant,
                                  smoothing), _by_muscle(ref["derivative"], muscles.names), 1e-12)


# --------------------------------------------------------------------------------------------
# CasADi
# --------------------------------------------------------------------------------------------


def test_casadi_equals_numpy_with_finite_hessians(muscles):
    """The same functions on CasADi SX (and MX) symbols equal the numpy values to 1e-12 and have
    finite Hessians at a random operating point."""
    n = len(muscles)
    rng = np.random.default_rng(11)
    a_v = rng.uniform(0.05, 1.0, n)
    lmt_v = muscles.tendon_slack_length + muscles.optimal_fiber_length * rng.uniform(0.7, 1.3, n)
    vmt_v = rng.uniform(-0.5, 0.5, n)
    ft_v = rng.uniform(0.1, 1.0, n)
    dft_v = rng.uniform(-2.0, 2.0, n)
    e_v = rng.uniform(0.0, 1.0, n)
    lmt_c = lmt_v + muscles.tendon_slack_length * (dg.tendon_force_length_inverse(ft_v) - 1.0)
    for sym in (ca.SX, ca.MX):
        a, lmt, vmt, ft, dft, e = (sym.sym(name, n) for name in ("a", "lmt", "vmt", "ft", "dft", "e"))
        rigid = dg.rigid_tendon_force(a, lmt, vmt, muscles)
        lo, hi = dg.force_bounds(lmt, vmt, muscles)
        implicit = dg.compliant_tendon_force(a, lmt, ft, muscles, vmt=vmt, normalized_tendon_force_derivative=dft)
        explicit = dg.compliant_tendon_force(a, lmt, ft, muscles, vmt=vmt, mode="explicit")
        dadt = muscles.activation_dynamics(e, a)
        x = ca.vertcat(a, lmt, vmt, ft, dft, e)
        exprs = [rigid["tendon_force"], rigid["fiber_length"], rigid["pennation"], lo, hi, implicit["residual"],
                 implicit["tendon_force"], explicit["normalized_tendon_force_derivative"], dadt]
        f = ca.Function("f", [x], exprs)
        xr = np.concatenate([a_v, lmt_v, vmt_v, ft_v, dft_v, e_v])
        xc = np.concatenate([a_v, lmt_c, vmt_v, ft_v, dft_v, e_v])
        got_r = [np.asarray(v).ravel() for v in f(xr)]
        got_c = [np.asarray(v).ravel() for v in f(xc)]
        r = dg.rigid_tendon_force(a_v, lmt_v, vmt_v, muscles)
        lo_v, hi_v = dg.force_bounds(lmt_v, vmt_v, muscles)
        im = dg.compliant_tendon_force(a_v, lmt_c, ft_v, muscles, vmt=vmt_v,
                                       normalized_tendon_force_derivative=dft_v)
        ex = dg.compliant_tendon_force(a_v, lmt_c, ft_v, muscles, vmt=vmt_v, mode="explicit")
        for got, want in zip(got_r[:5], [r["tendon_force"], r["fiber_length"], r["pennation"], lo_v, hi_v]):
            _close(got, want, 1e-12)
        wanted = [im["residual"], im["tendon_force"], ex["normalized_tendon_force_derivative"]]
        for got, want in zip(got_c[5:8], wanted):
            _close(got, want, 1e-12)
        _close(got_r[8], muscles.activation_dynamics(e_v, a_v), 1e-12)
        total = sum(ca.sum1(v) for v in exprs)
        hess = ca.Function("h", [x], [ca.hessian(total, x)[0]])
        for point in (xr, xc):
            h = np.asarray(hess(point))
            assert h.shape == (6 * n, 6 * n) and np.all(np.isfinite(h))
    # the curves alone, on a symbolic scalar and a numeric per-muscle parameter
    lm = ca.SX.sym("lm", n)
    g = ca.Function("g", [lm], [dg.active_force_length(lm, muscles.active_force_width_scale),
                                dg.passive_force_length(lm, muscles.passive_fiber_strain_at_one_norm_force),
                                dg.force_velocity(lm - 1.0), dg.tendon_force_length(lm, 0.05),
                                dg.tendon_force_length_inverse(lm), dg.force_velocity_inverse(lm)])
    pts = np.linspace(0.5, 1.5, n)
    for got, want in zip(g(pts), [dg.active_force_length(pts), dg.passive_force_length(pts),
                                  dg.force_velocity(pts - 1.0), dg.tendon_force_length(pts, 0.05),
                                  dg.tendon_force_length_inverse(pts), dg.force_velocity_inverse(pts)]):
        _close(np.asarray(got).ravel(), want, 1e-12)
