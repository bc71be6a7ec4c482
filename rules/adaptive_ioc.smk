# Stage: ioc. The adaptive-IOC study (Weng et al. 2022): per participant a reference gait, the
# adaptive-reference IOC (one job per participant and initialisation) and the genetic-algorithm
# baseline (one job per participant), then the study's tables and figures.
#
# Subjects: "synthetic" (the known-weight problem on participant p01's model, 1.2 m/s, 1 Hz), the
# SYNTHETIC cohort p01..p10 of the sheet (references predicted with the study's reported weights)
# and the measured gait (the sheet's recorded adaptive_ioc subject, subject01: the Moco 2D
# reference on the generic 2D model, made consistent by the tracking preprocessing).

AIOC_RESULTS = "results/ioc/adaptive_ioc"
AIOC_DATA = "data/opensim_moco_2d_walking"
AIOC_FIGURES = ("fig_weight_error", "fig_gait", "fig_activations", "fig_rmse_before_after")
AIOC_TABLES = ("table_comparison", "table_summary", "table_correlations", "table_eta_grid")


wildcard_constraints:
    init="[a-z]+",


def aioc_config():
    return stage_config("studies")["adaptive_ioc"]


def aioc_cohort():
    if not study_enabled("adaptive_ioc"):
        return []
    chosen = aioc_config()["cohort"]
    synthetic = [s for s in SHEET.subjects("adaptive_ioc") if SHEET.row("adaptive_ioc", s).get("synthetic") in ("yes", True)]
    return [s for s in synthetic if chosen is None or s in chosen]


def aioc_measured():
    if not study_enabled("adaptive_ioc") or not aioc_config()["measured"]:
        return []
    return SHEET.subjects("adaptive_ioc", with_trial=True)[:1]


def aioc_kind(subject):
    if subject == "synthetic":
        return "synthetic"
    return "measured" if subject in aioc_measured() else "cohort"


def aioc_model_subject(subject):
    """Whose scaled model a job uses (None: the generic 2D model)."""
    kind = aioc_kind(subject)
    if kind == "synthetic":
        return aioc_config()["synthetic"]["participant"]
    return None if kind == "measured" else subject


def aioc_inputs(wildcards):
    files = {"generic": f"{AIOC_DATA}/2D_gait.osim", "coordinates": f"{AIOC_DATA}/referenceCoordinates.sto",
             "grf": f"{AIOC_DATA}/referenceGRF.sto", "loads": f"{AIOC_DATA}/referenceGRF.xml"}
    if aioc_config()["passive_torques"]["enabled"]:
        files["passive"] = aioc_config()["passive_torques"]["file"]
    owner = aioc_model_subject(wildcards.subject)
    if owner is not None:
        files["generic"] = SHEET.row("adaptive_ioc", owner)["model_file"]
        base = f"results/model/adaptive_ioc/{owner}"
        files.update(model=f"{base}/model.json", muscles=f"{base}/muscles.json", parameters=f"{base}/muscles.parquet")
    return files


def aioc_subject(wildcards):
    """The sheet values a job uses (of the participant whose model it runs)."""
    owner = aioc_model_subject(wildcards.subject)
    if owner is None:
        return {}
    row = SHEET.row("adaptive_ioc", owner)
    return {k: row[k] for k in ("body_mass_kg", "leg_length_m", "walking_speed_m_s", "stride_time_s")}


def aioc_true_weights(wildcards):
    kind = aioc_kind(wildcards.subject)
    if kind == "synthetic":
        return list(aioc_config()["synthetic"]["true_weights"])
    if kind == "cohort":
        return list(aioc_config()["true_weights"][wildcards.subject])
    return None


def aioc_initial_weights(wildcards):
    if wildcards.init == "ones":
        return list(aioc_config()["ioc"]["initial_weights"])
    return list(aioc_config()["synthetic"]["initial_weights"][wildcards.init])


def aioc_max_iterations(wildcards):
    cfg = aioc_config()
    return cfg["synthetic"]["max_iterations"] if wildcards.subject == "synthetic" else cfg["ioc"]["max_iterations"]


def aioc_settings(*sections, with_eta=True):
    """The study settings a job uses: ``sections`` plus the synthetic task (not its iteration
    counts or initialisations, which reach the jobs that use them as their own params). Without
    ``with_eta`` the ioc section leaves out the step size (the eta grid chooses it)."""
    cfg = aioc_config()
    out = {k: cfg[k] for k in ("n_intervals", "max_iter", "surrogates", "tracking", *sections)}
    if cfg["passive_torques"]["enabled"]:  # (off: no key, so the default config's params stay as they were)
        out["passive_torques"] = cfg["passive_torques"]
    if "ioc" in out:  # the iteration count arrives as its own param (synthetic or cohort)
        dropped = ("max_iterations", "initial_weights") if with_eta else ("max_iterations", "initial_weights", "eta")
        out["ioc"] = {k: v for k, v in cfg["ioc"].items() if k not in dropped}
    if "ga" in out:  # the GA's base solution is the prediction at the IOC's initial weights
        out["ioc"] = {"initial_weights": cfg["ioc"]["initial_weights"]}
    out["synthetic"] = {k: cfg["synthetic"][k] for k in ("participant", "speed_m_s", "stride_frequency_hz")}
    return out


def aioc_eta_auto():
    return aioc_config()["ioc"]["eta"] == "auto"


def aioc_eta_input(wildcards):
    """The eta grid's result, when the step size is ``auto``."""
    return {"eta_grid": f"{AIOC_RESULTS}/synthetic/eta_grid.parquet"} if aioc_eta_auto() else {}


def aioc_eta_grid_params():
    cfg = aioc_config()
    grid = cfg["eta_grid"]
    if grid["init"] not in cfg["synthetic"]["initial_weights"]:
        raise ValueError(f"config key studies.adaptive_ioc.eta_grid.init: {grid['init']!r} is not a key of "
                         f"studies.adaptive_ioc.synthetic.initial_weights ({sorted(cfg['synthetic']['initial_weights'])})")
    return {"etas": list(grid["etas"]), "iterations": int(grid["iterations"]),
            "initial_weights": list(cfg["synthetic"]["initial_weights"][grid["init"]]),
            "true_weights": list(cfg["synthetic"]["true_weights"])}


def aioc_report_inputs(wildcards):
    cfg = aioc_config()
    inits = sorted(cfg["synthetic"]["initial_weights"])
    return {
        "synthetic": expand(f"{AIOC_RESULTS}/synthetic/ioc_{{init}}.parquet", init=inits),
        "cohort_ioc": expand(f"{AIOC_RESULTS}/{{s}}/ioc_ones_solution.parquet", s=aioc_cohort()),
        "cohort_ga": expand(f"{AIOC_RESULTS}/{{s}}/ga_solution.parquet", s=aioc_cohort()),
        "cohort_references": expand(f"{AIOC_RESULTS}/{{s}}/reference.parquet", s=aioc_cohort()),
        "measured": expand(f"{AIOC_RESULTS}/{{s}}/ioc_ones_solution.parquet", s=aioc_measured()),
        "measured_references": expand(f"{AIOC_RESULTS}/{{s}}/reference.parquet", s=aioc_measured()),
        **aioc_eta_input(wildcards),
    }


def aioc_report_params():
    """Sheet anthropometrics of the cohort (for the correlation table)."""
    return {s: {k: SHEET.row("adaptive_ioc", s)[k] for k in ("body_mass_kg", "leg_length_m", "walking_speed_m_s",
                                                              "stride_time_s")} for s in aioc_cohort()}


rule adaptive_ioc_reference:
    input:
        unpack(aioc_inputs),
    output:
        reference=f"{AIOC_RESULTS}/{{subject}}/reference.parquet",
    params:
        kind=lambda w: aioc_kind(w.subject),
        subject=aioc_subject,
        true_weights=aioc_true_weights,
        settings=lambda w: aioc_settings(),
        stage_version=STAGE_VERSIONS["adaptive_ioc"],
    log:
        "logs/adaptive_ioc_reference/{subject}.log",
    benchmark:
        "benchmarks/adaptive_ioc_reference/{subject}.tsv"
    threads: 1
    resources:
        mem_mb=4000,
        runtime=30,
    script:
        "../workflow/scripts/adaptive_ioc_reference.py"


rule adaptive_ioc_eta_grid:
    input:
        unpack(aioc_inputs),
        reference=f"{AIOC_RESULTS}/{{subject}}/reference.parquet",
    output:
        grid=f"{AIOC_RESULTS}/{{subject}}/eta_grid.parquet",
    wildcard_constraints:
        subject="synthetic",
    params:
        subject=aioc_subject,
        grid=lambda w: aioc_eta_grid_params(),
        settings=lambda w: aioc_settings("ioc", with_eta=False),  # the grid chooses eta: not a param of it
        stage_version=STAGE_VERSIONS["adaptive_ioc"],
    log:
        "logs/adaptive_ioc_eta_grid/{subject}.log",
    benchmark:
        "benchmarks/adaptive_ioc_eta_grid/{subject}.tsv"
    threads: 1
    resources:
        mem_mb=4000,
        runtime=120,
    script:
        "../workflow/scripts/adaptive_ioc_eta_grid.py"


rule adaptive_ioc_run:
    input:
        unpack(aioc_inputs),
        unpack(aioc_eta_input),
        reference=f"{AIOC_RESULTS}/{{subject}}/reference.parquet",
    output:
        log=f"{AIOC_RESULTS}/{{subject}}/ioc_{{init}}.parquet",
        solution=f"{AIOC_RESULTS}/{{subject}}/ioc_{{init}}_solution.parquet",
    params:
        kind=lambda w: aioc_kind(w.subject),
        subject=aioc_subject,
        true_weights=aioc_true_weights,
        initial_weights=aioc_initial_weights,
        max_iterations=aioc_max_iterations,
        settings=lambda w: aioc_settings("ioc"),
        stage_version=STAGE_VERSIONS["adaptive_ioc"],
    log:
        "logs/adaptive_ioc_run/{subject}_{init}.log",
    benchmark:
        "benchmarks/adaptive_ioc_run/{subject}_{init}.tsv"
    threads: 1
    resources:
        mem_mb=4000,
        runtime=120,
    script:
        "../workflow/scripts/adaptive_ioc_run.py"


rule adaptive_ioc_ga:
    input:
        unpack(aioc_inputs),
        reference=f"{AIOC_RESULTS}/{{subject}}/reference.parquet",
    output:
        log=f"{AIOC_RESULTS}/{{subject}}/ga.parquet",
        solution=f"{AIOC_RESULTS}/{{subject}}/ga_solution.parquet",
    params:
        kind=lambda w: aioc_kind(w.subject),
        subject=aioc_subject,
        settings=lambda w: aioc_settings("ga"),
        stage_version=STAGE_VERSIONS["adaptive_ioc"],
    log:
        "logs/adaptive_ioc_ga/{subject}.log",
    benchmark:
        "benchmarks/adaptive_ioc_ga/{subject}.tsv"
    threads: 1
    resources:
        mem_mb=4000,
        runtime=720,
    script:
        "../workflow/scripts/adaptive_ioc_ga.py"


rule adaptive_ioc_report:
    input:
        unpack(aioc_report_inputs),
    output:
        weights="results/adaptive_ioc/synthetic/weights.csv",
        tables=expand("results/adaptive_ioc/{table}.{ext}", table=AIOC_TABLES, ext=("csv", "md")),
        figures=expand("results/adaptive_ioc/{figure}.png", figure=AIOC_FIGURES),
    params:
        anthropometrics=aioc_report_params(),
        true_weights=lambda w: aioc_config()["true_weights"],
        stage_version=STAGE_VERSIONS["adaptive_ioc"],
    log:
        "logs/adaptive_ioc_report/report.log",
    threads: 1
    resources:
        mem_mb=2000,
        runtime=10,
    script:
        "../workflow/scripts/adaptive_ioc_report.py"


# Study target: adaptive_ioc (Weng et al. 2022): the per-subject foundation (preprocessing, models,
# kinematics of the recorded subject) and the study's tables and figures.
rule adaptive_ioc:
    input:
        preprocess_targets("adaptive_ioc"),
        kinematics_targets("adaptive_ioc"),
        rules.adaptive_ioc_report.output if study_enabled("adaptive_ioc") else [],
