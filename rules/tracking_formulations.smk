# Stage: collocation. Rules arrive with their issue (see README, 'Status').


# ---- Study tracking_formulations (Febrer-Nafria et al. 2020) ---------------------------------------
# Eight formulations x two pelvis-residual tolerances x five initial guesses per trial. One job per
# (trial, formulation): the NLP is built once and solved ten times (tolerances are NLP parameters);
# each run is its own Parquet. Trials: the study's subjects and the synthetic crutch trial.

TF_FORMULATIONS = ("A1", "A2", "B1", "B2", "C1", "C2", "D1", "D2")
TF_TOLERANCES = ("half", "full")
TF_GUESSES = ("data", "decimated", "mean", "random10", "random100")
TF_FIGURES = ("coordinates", "reactions", "torques", "convergence")


def tf_settings():
    return stage_config("studies")["tracking_formulations"]


def tf_crutch_trial():
    """Name of the synthetic crutch trial, or None when it is off."""
    ct = config["studies"]["tracking_formulations"]["crutch_trial"]
    return ct["name"] if study_enabled("tracking_formulations") and ct["enabled"] else None


def tf_trials():
    return list(trial_subjects("tracking_formulations")) + ([tf_crutch_trial()] if tf_crutch_trial() else [])


def tf_subject_inputs(subject):
    return {
        "model": f"results/model/tracking_formulations/{subject}/model.json",
        "trial": f"results/preprocess/tracking_formulations/{subject}/trial.parquet",
        "events": f"results/preprocess/tracking_formulations/{subject}/events.parquet",
        "ik": f"results/kinematics/tracking_formulations/{subject}/ik.parquet",
        "id": f"results/kinematics/tracking_formulations/{subject}/id.parquet",
        "residuals": f"results/kinematics/tracking_formulations/{subject}/residuals.parquet",
    }


def tf_solve_inputs(wildcards):
    if wildcards.trial == tf_crutch_trial():
        d = f"results/tracking_formulations/{wildcards.trial}/trial"
        source = config["studies"]["tracking_formulations"]["crutch_trial"]["source"]
        return {"model": f"results/model/tracking_formulations/{source}/model.json", "markers": f"{d}/markers.trc",
                "grf": f"{d}/grf.mot", "loads": f"{d}/external_loads.xml", "coordinates": f"{d}/coordinates.parquet"}
    return tf_subject_inputs(wildcards.trial)


def tf_crutch_inputs(wildcards):
    return tf_subject_inputs(config["studies"]["tracking_formulations"]["crutch_trial"]["source"])


rule tracking_formulations_crutch_trial:
    input:
        unpack(tf_crutch_inputs),
    output:
        markers="results/tracking_formulations/{trial}/trial/markers.trc",
        grf="results/tracking_formulations/{trial}/trial/grf.mot",
        loads="results/tracking_formulations/{trial}/trial/external_loads.xml",
        coordinates="results/tracking_formulations/{trial}/trial/coordinates.parquet",
    params:
        settings=lambda w: tf_settings(),
        solver=lambda w: stage_config("solver"),
        stage_version=STAGE_VERSIONS["tracking_formulations"],
    log:
        "logs/tracking_formulations_crutch_trial/{trial}.log",
    benchmark:
        "benchmarks/tracking_formulations_crutch_trial/{trial}.tsv"
    threads: 1
    resources:
        mem_mb=4000,
        runtime=60,
    script:
        "../workflow/scripts/tracking_formulations_crutch_trial.py"


rule tracking_formulations_solve:
    input:
        unpack(tf_solve_inputs),
    output:
        expand("results/tracking_formulations/{{trial}}/{{formulation}}_{tolerance}_{guess}.parquet",
               tolerance=TF_TOLERANCES, guess=TF_GUESSES),
    wildcard_constraints:
        formulation="|".join(TF_FORMULATIONS),
    params:
        settings=lambda w: tf_settings(),
        solver=lambda w: stage_config("solver"),
        crutch_trial=lambda w: w.trial == tf_crutch_trial(),
        stage_version=STAGE_VERSIONS["tracking_formulations"],
    log:
        "logs/tracking_formulations_solve/{trial}/{formulation}.log",
    benchmark:
        "benchmarks/tracking_formulations_solve/{trial}/{formulation}.tsv"
    threads: 1
    resources:
        mem_mb=4000,
        runtime=240,
    script:
        "../workflow/scripts/tracking_formulations_solve.py"


rule tracking_formulations_table:
    input:
        runs=expand("results/tracking_formulations/{{trial}}/{formulation}_{tolerance}_{guess}.parquet",
                    formulation=TF_FORMULATIONS, tolerance=TF_TOLERANCES, guess=TF_GUESSES),
    output:
        csv="results/tracking_formulations/{trial}/table_formulations.csv",
        md="results/tracking_formulations/{trial}/table_formulations.md",
        runs="results/tracking_formulations/{trial}/runs.csv",
        coordinates="results/tracking_formulations/{trial}/fig_coordinates.png",
        reactions="results/tracking_formulations/{trial}/fig_reactions.png",
        torques="results/tracking_formulations/{trial}/fig_torques.png",
        convergence="results/tracking_formulations/{trial}/fig_convergence.png",
    params:
        settings=lambda w: tf_settings(),
    log:
        "logs/tracking_formulations_table/{trial}.log",
    threads: 1
    resources:
        mem_mb=2000,
        runtime=10,
    script:
        "../workflow/scripts/tracking_formulations_table.py"


# Study target: the per-subject stages and the table of every trial.
rule tracking_formulations:
    input:
        preprocess_targets("tracking_formulations"),
        kinematics_targets("tracking_formulations"),
        expand("results/tracking_formulations/{trial}/table_formulations.csv", trial=tf_trials()),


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


# The engine's predictive reference problem: muscle-driven symmetric half gait cycle of the 2D
# model at the reference's average speed and duration (warm from the tracking chain).
rule predict_2d:
    input:
        model="data/opensim_moco_2d_walking/2D_gait.osim",
        coordinates="data/opensim_moco_2d_walking/referenceCoordinates.sto",
        grf="data/opensim_moco_2d_walking/referenceGRF.sto",
        loads="data/opensim_moco_2d_walking/referenceGRF.xml",
    output:
        solution="results/collocation/reference/predict_2d/solution.parquet",
    params:
        settings=lambda w: stage_config("collocation")["predict_2d"],
        stage_version=STAGE_VERSIONS["collocation"],
    log:
        "logs/predict_2d/reference.log",
    benchmark:
        "benchmarks/predict_2d/reference.tsv"
    threads: 1
    resources:
        mem_mb=4000,
        runtime=60,
    script:
        "../workflow/scripts/predict_2d.py"


# The engine's full-body reference problem: torque-driven tracking of the Rajagopal walk
# (contact spheres from the model's separate contact files, pelvis residuals bounded).
rule track_3d:
    input:
        model="data/opensim_rajagopal_walk/subject_walk_scaled.osim",
        geometry="data/opensim_rajagopal_walk/subject_walk_scaled_ContactGeometrySet.xml",
        forces="data/opensim_rajagopal_walk/subject_walk_scaled_ContactForceSet.xml",
        coordinates="data/opensim_rajagopal_walk/coordinates.sto",
        grf="data/opensim_rajagopal_walk/grf_walk.mot",
        loads="data/opensim_rajagopal_walk/grf_walk.xml",
    output:
        solution="results/collocation/reference/track_3d/solution.parquet",
    params:
        settings=lambda w: stage_config("collocation")["track_3d"],
        stage_version=STAGE_VERSIONS["collocation"],
    log:
        "logs/track_3d/reference.log",
    benchmark:
        "benchmarks/track_3d/reference.tsv"
    threads: 1
    resources:
        mem_mb=8000,
        runtime=60,
    script:
        "../workflow/scripts/track_3d.py"


# The engine's three reference problems (part of `all`).
rule engine_reference:
    input:
        "results/collocation/reference/track_2d/solution.parquet",
        "results/collocation/reference/predict_2d/solution.parquet",
        "results/collocation/reference/track_3d/solution.parquet",
