# Stage: model. The subject's OpenSim model, scaled as its data allow, saved as gaitflow's JSON
# model description (Pinocchio is rebuilt from it without re-parsing XML).

from gaitflow.stages import STAGE_VERSIONS


rule scale_model:
    input:
        unpack(model_files),
    output:
        model="results/model/{study}/{subject}/model.json",
    params:
        subject=subject_params("model"),
        settings=stage_config("model"),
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
