# Stage: preprocess. Raw trial files of one subject -> trial.parquet (+ events, cycles).


rule preprocess_trial:
    input:
        unpack(subject_files),
    output:
        trial="results/preprocess/{study}/{subject}/trial.parquet",
        events="results/preprocess/{study}/{subject}/events.parquet",
        cycles="results/preprocess/{study}/{subject}/cycles.parquet",
    params:
        subject=subject_params("preprocess"),
        settings=stage_config("preprocess"),
        stage_version=STAGE_VERSIONS["preprocess"],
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
