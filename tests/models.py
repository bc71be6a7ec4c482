"""The shipped OpenSim models every importer-level test runs on."""

from pathlib import Path

DATA = Path(__file__).resolve().parents[1] / "data"

#: short name -> .osim path (OpenSim 3.0 and 4.x files; see data/SOURCES.md)
SHIPPED_MODELS = {
    "2d": DATA / "opensim_moco_2d_walking/2D_gait.osim",
    "gait1018": DATA / "opensim_gait10dof18musc/moco/walk_gait1018_subject01.osim",
    "rajagopal": DATA / "opensim_rajagopal_walk/subject_walk_scaled.osim",
    "armless18": DATA / "opensim_moco_18musc_walk/subject_walk_armless_18musc.osim",
    "gait2392": DATA / "ceinms_rt_subject06_walk45/gait2392.osim",
    "falisse": DATA / "falisse2019_3dpredictsim/subject1_v2.osim",
}
