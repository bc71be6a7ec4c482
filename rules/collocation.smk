# Stage: collocation. Rules arrive with their issue (see README, 'Status').


# Study target: tracking_formulations (Febrer-Nafria et al. 2020). Until the study's stages land,
# the target builds the real preprocessing of its subjects.
rule tracking_formulations:
    input:
        preprocess_targets("tracking_formulations"),
        kinematics_targets("tracking_formulations"),
        "results/collocation/reference/track_2d/solution.parquet",


# The engine's reference problem: torque-driven tracking of the Moco 2D walking reference.
rule track_2d:
    input:
        model="data/opensim_moco_2d_walking/2D_gait.osim",
        coordinates="data/opensim_moco_2d_walking/referenceCoordinates.sto",
        grf="data/opensim_moco_2d_walking/referenceGRF.sto",
        loads="data/opensim_moco_2d_walking/referenceGRF.xml",
    output:
        solution="results/collocation/reference/track_2d/solution.parquet",
    params:
        settings=lambda w: stage_config("collocation")["track_2d"],
        stage_version=STAGE_VERSIONS["collocation"],
    log:
        "logs/track_2d/reference.log",
    benchmark:
        "benchmarks/track_2d/reference.tsv"
    threads: 1
    resources:
        mem_mb=4000,
        runtime=30,
    script:
        "../workflow/scripts/track_2d.py"
