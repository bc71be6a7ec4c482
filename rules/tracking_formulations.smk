# Study tracking_formulations (Febrer-Nafria et al. 2020): which direct-collocation tracking
# formulation gives a dynamically consistent gait. Per trial (the study's recorded subjects and the
# synthetic crutch trial) one solve job per formulation (10 runs each), then the table and figures.
# Outputs under results/tracking_formulations/<trial>/. Helpers and key lists: rules/common.smk.


rule tracking_formulations_crutch_trial:
    input:
        unpack(tf_crutch_inputs),
    output:
        markers=f"{TF_RESULTS}/{{trial}}/trial/markers.trc",
        grf=f"{TF_RESULTS}/{{trial}}/trial/grf.mot",
        loads=f"{TF_RESULTS}/{{trial}}/trial/external_loads.xml",
        coordinates=f"{TF_RESULTS}/{{trial}}/trial/coordinates.parquet",
    params:
        settings=tf_crutch_trial_settings,
        solver=lambda w: stage_config("solver"),
        stage_version=STAGE_VERSIONS["tracking_formulations"],
    log:
        "logs/tracking_formulations/crutch_trial/{trial}.log",
    benchmark:
        "benchmarks/tracking_formulations/crutch_trial/{trial}.tsv"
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
        expand(f"{TF_RESULTS}/{{{{trial}}}}/{{{{formulation}}}}_{{tolerance}}_{{guess}}.parquet",
               tolerance=TF_TOLERANCES, guess=TF_GUESSES),
    wildcard_constraints:
        formulation="|".join(TF_FORMULATIONS),
    params:
        settings=tf_solve_settings,
        solver=lambda w: stage_config("solver"),
        crutch_trial=lambda w: w.trial == tf_crutch_trial(),
        stage_version=STAGE_VERSIONS["tracking_formulations"],
    log:
        "logs/tracking_formulations/solve/{trial}/{formulation}.log",
    benchmark:
        "benchmarks/tracking_formulations/solve/{trial}/{formulation}.tsv"
    threads: 1
    resources:
        mem_mb=tf_solve_mem_mb,
        runtime=240,
    script:
        "../workflow/scripts/tracking_formulations_solve.py"


rule tracking_formulations_table:
    input:
        runs=tf_runs,
    output:
        csv=tf_report(f"{TF_RESULTS}/{{trial}}/table_formulations.csv"),
        md=f"{TF_RESULTS}/{{trial}}/table_formulations.md",
        runs=tf_report(f"{TF_RESULTS}/{{trial}}/runs.csv"),
        coordinates=tf_report(f"{TF_RESULTS}/{{trial}}/fig_coordinates.png"),
        reactions=tf_report(f"{TF_RESULTS}/{{trial}}/fig_reactions.png"),
        torques=tf_report(f"{TF_RESULTS}/{{trial}}/fig_torques.png"),
        convergence=tf_report(f"{TF_RESULTS}/{{trial}}/fig_convergence.png"),
    params:
        settings=tf_table_settings,
        stage_version=STAGE_VERSIONS["tracking_formulations"],
    log:
        "logs/tracking_formulations/table/{trial}.log",
    benchmark:
        "benchmarks/tracking_formulations/table/{trial}.tsv"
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
        expand(f"{TF_RESULTS}/{{trial}}/table_formulations.csv", trial=tf_trials()),
        expand(f"{TF_RESULTS}/{{trial}}/paper_comparison.csv", trial=tf_trials()),


# The paper's Table 3 (docs/tracking_formulations/paper_values.csv) beside one trial's table.
rule tracking_formulations_paper_comparison:
    input:
        table=f"{TF_RESULTS}/{{trial}}/table_formulations.csv",
        runs=f"{TF_RESULTS}/{{trial}}/runs.csv",
        paper=TF_PAPER_VALUES,
        run=f"{TF_RESULTS}/{{trial}}/D1_full_data.parquet",
    output:
        csv=tf_report(f"{TF_RESULTS}/{{trial}}/paper_comparison.csv"),
        md=f"{TF_RESULTS}/{{trial}}/paper_comparison.md",
    params:
        settings=tf_solve_settings,
        synthetic=lambda w: w.trial == tf_crutch_trial(),
        stage_version=STAGE_VERSIONS["tracking_formulations"],
    log:
        "logs/tracking_formulations/paper_comparison/{trial}.log",
    benchmark:
        "benchmarks/tracking_formulations/paper_comparison/{trial}.tsv"
    threads: 1
    resources:
        mem_mb=1000,
        runtime=5,
    script:
        "../workflow/scripts/tracking_formulations_paper_comparison.py"
