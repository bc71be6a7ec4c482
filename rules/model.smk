# Stage: model. The subject's OpenSim model, scaled as its data allow, saved as gaitflow's JSON
# model description (Pinocchio is rebuilt from it without re-parsing XML).


rule scale_model:
    input:
        unpack(model_files),
    output:
        model="results/model/{study}/{subject}/model.json",
        muscles="results/model/{study}/{subject}/muscles.json",
        parameters="results/model/{study}/{subject}/muscles.parquet",
    params:
        subject=subject_params("model"),
        settings=model_settings,
        stage_version=STAGE_VERSIONS["model"],
    log:
        "logs/scale_model/{study}/{subject}.log",
    benchmark:
        "benchmarks/scale_model/{study}/{subject}.tsv"
    threads: 1
    resources:
        mem_mb=2000,
        runtime=15,
    script:
        "../workflow/scripts/scale_model.py"


rule muscle_geometry:
    input:
        model="results/model/{study}/{subject}/model.json",
        muscles="results/model/{study}/{subject}/muscles.json",
        ik="results/kinematics/{study}/{subject}/ik.parquet",
    output:
        geometry="results/muscles/{study}/{subject}/geometry.parquet",
        surrogates="results/muscles/{study}/{subject}/surrogates.json",
        fit="results/muscles/{study}/{subject}/surrogate_fit.parquet",
    params:
        settings=stage_config("muscles"),
        stage_version=STAGE_VERSIONS["muscle_geometry"],
    log:
        "logs/muscle_geometry/{study}/{subject}.log",
    benchmark:
        "benchmarks/muscle_geometry/{study}/{subject}.tsv"
    threads: 1
    resources:
        mem_mb=2000,
        runtime=60,
    script:
        "../workflow/scripts/muscle_geometry.py"
