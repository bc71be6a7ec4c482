# Helpers only: input functions and per-subject params. No rules here.
# A subject's jobs read only that subject's row of the sheet (SHEET, validated in the Snakefile),
# so editing one row reruns that subject alone.

import math

from gaitflow.config import SUBJECT_FILE_COLUMNS, has_trial

STUDIES = ("tracking_formulations", "force_sharing", "adaptive_ioc")


wildcard_constraints:
    study="|".join(STUDIES),
    subject="[A-Za-z0-9][A-Za-z0-9_.-]*",


def study_enabled(study):
    return bool(config["studies"][study]["enabled"])


def trial_subjects(study):
    """Subjects of a study with recorded data (markers or coordinates) to preprocess."""
    return SHEET.subjects(study, with_trial=True) if study_enabled(study) else []


def canonical(value):
    """Recursively key-sorted copy: params compare by repr, so key order must not matter."""
    if isinstance(value, dict):
        return {k: canonical(value[k]) for k in sorted(value)}
    if isinstance(value, list):
        return [canonical(v) for v in value]
    return value


def stage_config(section):
    """The config section a stage uses, in canonical form (for params:)."""
    return canonical(config[section])


#: Sheet columns each stage reads (so editing e.g. `notes` or `height_m` reruns only what uses it).
STAGE_COLUMNS = {
    "preprocess": ("subject", "study", "synthetic", "model_file", "markers_file", "grf_file",
                   "external_loads_file", "emg_file", "coordinates_file", "start_s", "end_s"),
    "model": ("subject", "study", "body_mass_kg", "height_m", "leg_length_m", "model_file", "static_file",
              "scale_setup_file"),
}


def subject_params(stage):
    """Params function: the columns of the subject's sheet row that ``stage`` reads, as plain
    values in a fixed order (stable repr, so params compare exactly)."""

    def params(wildcards):
        row = SHEET.row(wildcards.study, wildcards.subject)
        return {k: (None if isinstance(row[k], float) and math.isnan(row[k]) else row[k])
                for k in sorted(STAGE_COLUMNS[stage])}

    return params


def model_settings(wildcards):
    """The model stage's settings for the subject's study (the max-isometric-force method resolved)."""
    settings = stage_config("model")
    settings["max_isometric_force"] = settings["max_isometric_force"][wildcards.study]
    return settings


def subject_files(wildcards):
    """Input files named in the subject's row (only those present)."""
    row = SHEET.row(wildcards.study, wildcards.subject)
    return {col: row[col] for col in SUBJECT_FILE_COLUMNS if row.get(col)}


def model_files(wildcards):
    """Files the model stage reads: the generic model, and the static trial + scale setup."""
    row = SHEET.row(wildcards.study, wildcards.subject)
    return {col: row[col] for col in ("model_file", "static_file", "scale_setup_file") if row.get(col)}


def ik_tasks_file(wildcards):
    """The subject's IK task weights file, if the sheet names one."""
    row = SHEET.row(wildcards.study, wildcards.subject)
    return [row["ik_tasks_file"]] if row.get("ik_tasks_file") else []


def study_subjects(study):
    """Every subject of a study (recorded or synthetic)."""
    return SHEET.subjects(study) if study_enabled(study) else []


def preprocess_targets(study):
    return expand(
        "results/preprocess/{study}/{subject}/trial.parquet",
        study=study,
        subject=trial_subjects(study),
    )


def kinematics_targets(study):
    """Per-subject foundation of a study: models of all subjects; IK and ID of recorded ones."""
    return expand("results/model/{study}/{subject}/model.json", study=study, subject=study_subjects(study)) + expand(
        "results/kinematics/{study}/{subject}/{table}.parquet",
        study=study,
        subject=trial_subjects(study),
        table=("ik", "id"),
    ) + expand("results/muscles/{study}/{subject}/geometry.parquet", study=study, subject=trial_subjects(study))
