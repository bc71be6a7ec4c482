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


def subject_row(wildcards):
    """The subject's sheet row as plain values (stable repr, so params compare exactly)."""
    row = SHEET.row(wildcards.study, wildcards.subject)
    return {k: (None if isinstance(v, float) and math.isnan(v) else v) for k, v in sorted(row.items())}


def subject_files(wildcards):
    """Input files named in the subject's row (only those present)."""
    row = SHEET.row(wildcards.study, wildcards.subject)
    return {col: row[col] for col in SUBJECT_FILE_COLUMNS if row.get(col)}


def preprocess_targets(study):
    return expand(
        "results/preprocess/{study}/{subject}/trial.parquet",
        study=study,
        subject=trial_subjects(study),
    )
