"""A subject recorded as one C3D (markers + two force plates) preprocessed to OpenSim-frame GRF per foot.

The C3D is written with ezc3d: lab frame z up, y left (the usual lab convention), two type-2
plates whose corners make the plate frame equal to the lab frame and whose transducer origin is
at the surface centre (ORIGIN = 0), so the analog channels are simply the load ON the plate:
F_on = (0, 0, -700) N and M = P x F_on + (0, 0, Tz) about the plate centre, with P the COP
offset from the centre. Expected ground reaction on the subject, in OpenSim ground
(x = x_lab, y = z_lab, z = -y_lab): force (0, 700, 0) N, COP (c_x + dx, 0, -(c_y + dy)) m,
torque (0, -Tz, 0) with Tz in N m.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from gaitflow.config import validate_config
from gaitflow.signal.trial import preprocess_trial

ezc3d = pytest.importorskip("ezc3d")

ROOT = Path(__file__).resolve().parents[3]
POINT_RATE, ANALOG_RATE, DURATION = 100.0, 1000.0, 1.6
PLATES = {  # plate centre (mm, lab), COP offset (mm), free moment on plate Tz (N mm), loaded span (s)
    1: (np.array([400.0, -100.0, 0.0]), np.array([30.0, 20.0, 0.0]), 4000.0, (0.2, 0.9)),
    2: (np.array([1100.0, 100.0, 0.0]), np.array([-40.0, 10.0, 0.0]), -3000.0, (0.7, 1.4)),
}
FZ = 700.0


def _int_param(c3d, name: str, values) -> None:
    array = np.asarray(values, dtype=int)
    param = ezc3d.ezc3d.Parameter(name)
    param.set(ezc3d.ezc3d.VecInt([int(v) for v in array.ravel(order="F")]), list(array.shape))
    c3d["parameters"].add_parameter("FORCE_PLATFORM", param)


def _write_walk(path: Path) -> None:
    c3d = ezc3d.c3d()
    n_frames = int(DURATION * POINT_RATE) + 1
    labels = ["R.Heel", "L.Heel", "S2"]
    c3d["parameters"]["POINT"]["UNITS"]["value"] = ["mm"]
    c3d["parameters"]["POINT"]["RATE"]["value"] = [POINT_RATE]
    c3d["parameters"]["POINT"]["LABELS"]["value"] = tuple(labels)
    points = np.ones((4, 3, n_frames))
    points[:3, 0, :] = (PLATES[1][0] + [0, 0, 50.0])[:, None]  # right heel over plate 1
    points[:3, 1, :] = (PLATES[2][0] + [0, 0, 50.0])[:, None]  # left heel over plate 2
    t = np.arange(n_frames) / POINT_RATE
    points[:3, 2, :] = np.vstack([500.0 + 1200.0 * t, np.zeros_like(t), 1000.0 + 20 * np.sin(2 * np.pi * t)])
    c3d["data"]["points"] = points

    samples = n_frames * int(ANALOG_RATE / POINT_RATE)
    time = np.arange(samples) / ANALOG_RATE
    analogs = np.zeros((1, 12, samples))
    corners = []
    for k, (centre, offset, tz, (t0, t1)) in PLATES.items():
        force = np.array([0.0, 0.0, -FZ])
        moment = np.cross(offset, force) + np.array([0.0, 0.0, tz])  # about the surface centre
        on = np.flatnonzero((time >= t0) & (time < t1))
        analogs[0, 6 * (k - 1) : 6 * k, on[0] : on[-1] + 1] = np.concatenate([force, moment])[:, None]
        a, b = 200.0, 300.0
        c = centre
        corners.append([[c[0] + a, c[1] + b, 0], [c[0] - a, c[1] + b, 0],
                        [c[0] - a, c[1] - b, 0], [c[0] + a, c[1] - b, 0]])
    c3d["parameters"]["ANALOG"]["RATE"]["value"] = [ANALOG_RATE]
    c3d["parameters"]["ANALOG"]["LABELS"]["value"] = tuple(
        f"{q}{k}" for k in (1, 2) for q in ("Fx", "Fy", "Fz", "Mx", "My", "Mz")
    )
    c3d["parameters"]["ANALOG"]["UNITS"]["value"] = tuple(["N"] * 3 + ["Nmm"] * 3) * 2
    c3d["data"]["analogs"] = analogs
    _int_param(c3d, "USED", [2])
    _int_param(c3d, "TYPE", [2, 2])
    _int_param(c3d, "ZERO", [1, 0])
    _int_param(c3d, "CHANNEL", np.arange(1, 13).reshape(2, 6).T)
    c3d.add_parameter("FORCE_PLATFORM", "CORNERS", np.transpose(np.array(corners), (2, 1, 0)))
    c3d.add_parameter("FORCE_PLATFORM", "ORIGIN", np.zeros((3, 2)))
    c3d.add_parameter("FORCE_PLATFORM", "CAL_MATRIX", np.zeros((6, 6, 2)))
    c3d.write(str(path))


@pytest.fixture(scope="module")
def c3d_path(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("c3d") / "walk.c3d"
    _write_walk(path)
    return path


def _preprocess(path: Path, grf_lowpass_hz: float | None):
    config = {"preprocess": {"grf": {"lowpass_hz": grf_lowpass_hz}}}
    settings = validate_config(config, ROOT / "workflow/schemas/config.schema.yaml")["preprocess"]
    row = {"subject": "lab01", "study": "force_sharing", "markers_file": str(path), "model_file": None}
    return preprocess_trial(row, settings, base_dir="/")


@pytest.fixture(scope="module")
def result(c3d_path: Path):
    """GRF unfiltered, so the wrench can be checked exactly."""
    return _preprocess(c3d_path, None)


def test_markers_rotated_to_opensim_frame(result) -> None:
    trial = result.trial
    # R.Heel lab (400, -100, 50) mm -> OpenSim (0.4, 0.05, 0.1) m
    np.testing.assert_allclose(trial[["R.Heel.x", "R.Heel.y", "R.Heel.z"]].iloc[50], [0.4, 0.05, 0.1], atol=1e-6)


def test_plates_assigned_to_feet_with_exact_wrench(result) -> None:
    trial = result.trial.set_index("time")
    for side, k, t_mid in (("r", 1, 0.45), ("l", 2, 1.15)):
        centre, offset, tz, _ = PLATES[k]
        row = trial.loc[trial.index[np.argmin(np.abs(trial.index - t_mid))]]
        np.testing.assert_allclose([row[f"grf_{side}.f{a}"] for a in "xyz"], [0.0, FZ, 0.0], atol=1e-6)
        cop_lab = (centre + offset) / 1000.0
        np.testing.assert_allclose(
            [row[f"grf_{side}.p{a}"] for a in "xyz"], [cop_lab[0], 0.0, -cop_lab[1]], atol=1e-6
        )
        np.testing.assert_allclose([row[f"grf_{side}.m{a}"] for a in "xyz"], [0.0, -tz / 1000.0, 0.0], atol=1e-6)
    # right foot unloaded before its contact: exactly zero
    assert (trial.loc[trial.index < 0.15, "grf_r.fy"] == 0.0).all()
    assert result.metadata["applied_to_body"] == {"grf_r": "calcn_r", "grf_l": "calcn_l"}


def test_events_from_plates(result, c3d_path: Path) -> None:
    """Unfiltered: the 0 -> 700 N step between samples t and t + 1 ms crosses 20 N at
    t + 1 ms * 20/700 (linear interpolation). Filtered at 6 Hz, the ramp is smoothed, so the
    crossings move by a few tens of ms."""
    for res, tol in ((result, 1e-3), (_preprocess(c3d_path, 6.0), 0.05)):
        ev = res.events
        hs = ev[ev.event == "heel_strike"].set_index("side")["time"]
        to = ev[ev.event == "toe_off"].set_index("side")["time"]
        assert hs["r"] == pytest.approx(0.2, abs=tol) and to["r"] == pytest.approx(0.9, abs=tol)
        assert hs["l"] == pytest.approx(0.7, abs=tol) and to["l"] == pytest.approx(1.4, abs=tol)
