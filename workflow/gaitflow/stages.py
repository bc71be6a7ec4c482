"""Library stage versions.

Each rule passes its stage's version as a ``params:`` value, so a numerical change in the
library (bump the number here) reruns exactly the jobs of that stage. Kept free of heavy imports:
the Snakefile reads it while parsing.
"""

STAGE_VERSIONS: dict[str, int] = {
    "preprocess": 1,
    "model": 1,
    "inverse_kinematics": 1,
    "inverse_dynamics": 1,
    "muscle_geometry": 1,
    "collocation": 1,
    "force_sharing": 1,
    "adaptive_ioc": 2,  # 2: tracking in deg/cm, synthetic references used as they are, eta grid
    "tracking_formulations": 2,
}
