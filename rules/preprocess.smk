# Stage: preprocess. Raw trial files of one subject -> trial.parquet (+ events, cycles).

from gaitflow.signal.trial import STAGE_VERSION as PREPROCESS_VERSION


rule preprocess_trial:
    input:
        unpack(subject_files),
    output:
        trial="results/preprocess/{study}/{subject}/trial.parquet",
        events="results/preprocess/{study}/{subject}/events.parquet",
        cycles="results/preprocess/{study}/{subject}/cycles.parquet",
    params:
        subject=subject_row,
        settings=config["preprocess"],
        stage_version=PREPROCESS_VERSION,
    log:
        "logs/preprocess_trial/{study}/{subject}.log",
    benchmark:
        "benchmarks/preprocess_trial/{study}/{subject}.tsv"
    threads: 1
    resources:
        mem_mb=2000,
        runtime=15,
    script:
        "../workflow/scripts/preprocess_trial.py"
