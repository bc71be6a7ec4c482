"""Tracking formulations (gaitflow.studies.tracking_formulations.formulations): scaling, locked coordinates, the trial
reference, tolerances and the five initial guesses (reproducible from the seed)."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from gaitflow.errors import ModelError
from gaitflow.model.osim import read_osim
from gaitflow.studies.tracking_formulations import formulations as F
from tests.models import SHIPPED_MODELS


@pytest.fixture(scope="module")
def rajagopal():
    return read_osim(SHIPPED_MODELS["rajagopal"])


@pytest.fixture(scope="module")
def model27(rajagopal):
    return rajagopal.with_locked([c for c in F.LOCKED_27DOF if c in rajagopal.independent])


def test_scaling_derives_units_from_mass_length_angle_time() -> None:
    s = F.Scaling()  # the study: mass 0.25, length 2, angle 1, time 10
    assert s.factor("velocity") == pytest.approx(0.2)
    assert s.factor("angular_acceleration") == pytest.approx(0.01)
    assert s.factor("force") == pytest.approx(0.25 * 2 / 100)  # kg m / s^2
    assert s.factor("moment") == pytest.approx(0.25 * 4 / 100)
    assert s.nominal("jerk") == pytest.approx(1000 / 2)
    with pytest.raises(KeyError):
        s.factor("power")


def test_the_study_model_has_27_dof(rajagopal, model27) -> None:
    assert len(rajagopal.independent) == 31 and len(model27.independent) == 27
    assert {"pro_sup_r", "pro_sup_l", "mtp_angle_r", "mtp_angle_l"}.isdisjoint(model27.independent)
    assert [c for c in model27.independent if c.startswith("pelvis")] == [
        "pelvis_tilt", "pelvis_list", "pelvis_rotation", "pelvis_tx", "pelvis_ty", "pelvis_tz"]


def test_locked_coordinates_are_held_in_the_map(rajagopal) -> None:
    locked = rajagopal.with_locked(["pro_sup_r", "elbow_flex_l"], {"pro_sup_r": 0.3})
    rng = np.random.default_rng(1)
    q = rng.uniform(-0.3, 0.3, len(locked.independent))
    full = dict(zip(locked.independent, q, strict=True))
    full["pro_sup_r"] = 0.3
    full["elbow_flex_l"] = rajagopal.coordinates["elbow_flex_l"].default_value
    q_full = np.array([full[c] for c in rajagopal.independent])
    np.testing.assert_allclose(locked.q_pin(q), rajagopal.q_pin(q_full), atol=1e-15)
    assert "pro_sup_r" in rajagopal.independent  # the original is untouched
    with pytest.raises(ModelError, match="does not have"):
        rajagopal.with_locked(["no_such"])
    with pytest.raises(ModelError, match="coupled"):
        rajagopal.with_locked(["knee_angle_r"])  # drives the patella coupler


def _reference(model, n: int = 31, duration: float = 0.3) -> F.TrialReference:
    t = np.linspace(0.0, duration, n)
    coords = list(model.independent)
    q = 0.1 * np.sin(2 * np.pi * t[None, :] + np.arange(len(coords))[:, None])
    loads = [F.Load("grf_l", "calcn_l", "foot", (0.5, 0.0, -0.1)), F.Load("grf_r", "calcn_r", "foot", (0.9, 0.0, 0.1))]
    gr = np.vstack([np.full(n, v) for v in (10, 700, 5, 1, 2, 3, -10, 600, -5, -1, -2, -3)]).astype(float)
    pelvis = [c for c in coords if c.startswith("pelvis")]
    act = [c for c in coords if c not in pelvis]
    return F.TrialReference(t, coords, q, ["m1"], np.zeros((3, n)), loads, gr, np.zeros((len(act), n)), act,
                            np.arange(1.0, 7.0), pelvis)


def test_tolerances_half_and_full(model27) -> None:
    ref = _reference(model27)
    tol = F.tolerances(model27, ref)
    np.testing.assert_allclose(tol["half"], 0.5 * np.arange(1.0, 7.0))
    # pelvis_tilt, list, rotation (N m) then tx, ty, tz (N)
    np.testing.assert_allclose(tol["full"], [0.01, 0.01, 0.01, 0.1, 0.1, 0.1])


def test_initial_guesses_are_reproducible_from_the_seed(model27) -> None:
    ref = _reference(model27)
    every = ["q", "qd", "qdd", "jerk", "gr"]
    a = F.guess_set(model27, ref, 8, ["q", "qd", "qdd"], seed=3)
    b = F.guess_set(model27, ref, 8, ["q", "qd", "qdd"], seed=3)
    c = F.guess_set(model27, ref, 8, every, seed=3)  # another formulation (jerk, GR controls)
    d = F.guess_set(model27, ref, 8, ["q", "qd", "qdd"], seed=4)
    assert list(a) == list(F.GUESSES)
    for name in F.GUESSES:
        for var in ("q", "qd", "qdd"):
            assert a[name][var].shape == (27, 9)
            np.testing.assert_array_equal(a[name][var], b[name][var])
            np.testing.assert_array_equal(a[name][var], c[name][var])  # identical across formulations
    assert not np.allclose(a["random10"]["q"], d["random10"]["q"])
    # data guess: the IK on the mesh; mean guess: constant data means
    mesh = np.linspace(0, 0.3, 9)
    np.testing.assert_allclose(a["data"]["q"], np.vstack([np.interp(mesh, ref.time, r) for r in ref.q]), atol=1e-12)
    np.testing.assert_allclose(a["mean"]["q"], np.repeat(ref.q.mean(axis=1, keepdims=True), 9, axis=1))
    # random sinusoids stay within their bounds about the means: 20 deg, 5 cm; 500 N normal forces
    lin = np.array([model27.coordinates[n].motion_type == "translational" for n in model27.independent])
    dev = np.abs(c["random100"]["q"] - ref.q.mean(axis=1, keepdims=True))
    assert (dev[~lin] <= np.radians(20) + 1e-12).all() and (dev[lin] <= 0.05 + 1e-12).all()
    assert dev[~lin].max() > np.radians(5)  # and they do move
    fy = [i for i, lab in enumerate(ref.reaction_labels) if lab.endswith(".fy")]
    assert (np.abs(c["random10"]["gr"][fy] - ref.reactions[fy].mean(axis=1, keepdims=True)) <= 500 + 1e-9).all()


def test_trial_reference_moments_about_the_foot_point(model27) -> None:
    n = 12
    t = np.linspace(0.0, 0.11, n)
    rng = np.random.default_rng(0)
    trial = pd.DataFrame({"time": t})
    for m in ("R.ASIS", "L.ASIS"):
        for a in "xyz":
            trial[f"{m}.{a}"] = rng.normal(size=n)
    raw = {}
    for side in ("r", "l"):
        f = np.column_stack([rng.normal(0, 50, n), rng.uniform(300, 800, n), rng.normal(0, 50, n)])
        cop = np.column_stack([rng.uniform(0, 1, n), np.zeros(n), rng.uniform(-0.2, 0.2, n)])
        tq = np.column_stack([np.zeros(n), rng.normal(0, 5, n), np.zeros(n)])
        raw[side] = (f, cop, tq)
        for k, key in enumerate("fpm"):
            for a, axis in enumerate("xyz"):
                trial[f"grf_{side}.{key}{axis}"] = raw[side][k][:, a]
    ik = pd.DataFrame({"time": t, **{c: np.zeros(n) for c in model27.independent}})
    names = {c: F._moment_name(model27, c) for c in model27.independent}
    id_table = pd.DataFrame({"time": t, **{names[c]: np.ones(n) for c in model27.independent}})
    residuals = id_table[["time", *[names[c] for c in model27.independent if c.startswith("pelvis")]]] * 2
    residuals["time"] = t
    ref = F.trial_reference(model27, trial, ik, id_table, residuals, {"grf_r": "calcn_r", "grf_l": "calcn_l"},
                            (0, 0.11))
    assert ref.markers == ["L.ASIS", "R.ASIS"] and ref.reaction_labels[:3] == ["grf_l.fx", "grf_l.fy", "grf_l.fz"]
    np.testing.assert_allclose(ref.residual_rms, 2.0)
    for k, load in enumerate(ref.loads):
        f, cop, tq = raw[load.name[-1]]
        point = np.asarray(load.point)
        assert point[1] == 0.0
        moment = ref.reactions[6 * k + 3: 6 * k + 6].T
        # the same wrench about the ground origin: p x F + M = cop x F + T
        np.testing.assert_allclose(np.cross(point, f) + moment, np.cross(cop, f) + tq, atol=1e-9)


def test_pelvis_residuals_with_the_loads_carried_to_the_root(model27) -> None:
    """The NLP's pelvis residuals (every load applied at the pelvis) equal the pelvis rows of the
    inverse dynamics with each load at its own body, feet and a moving (crutch-like) tip alike."""
    loads = [F.Load("grf_l", "calcn_l", "foot", (0.5, 0.0, -0.1)), F.Load("grf_r", "calcn_r", "foot", (0.9, 0.0, 0.1)),
             F.Load("grf_crutch_r", "hand_r", "tip", (0.0, -0.8, 0.05))]
    evaluate, pelvis, markers = F.dynamics_functions(model27, loads, ["R.ASIS"])
    names = list(model27.independent)
    rows = [names.index(c) for c in names if c.startswith("pelvis")]
    rng = np.random.default_rng(2)
    for _ in range(3):
        q, qd, qdd = (rng.uniform(-0.5, 0.5, len(names)) for _ in range(3))
        gr = rng.normal(0.0, 300.0, 15)
        tau = np.array(evaluate(q, qd, qdd, gr)[0]).ravel()
        np.testing.assert_allclose(np.array(pelvis(q, qd, qdd, gr)).ravel(), tau[rows], rtol=1e-10, atol=1e-9)
        np.testing.assert_allclose(np.array(markers(q)).ravel(), np.array(evaluate(q, qd, qdd, gr)[1]).ravel())
