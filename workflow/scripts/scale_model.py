"""Rule scale_model: the subject's OpenSim model, scaled as its data allow -> model.json, muscles."""

from _common import rule_logging

from gaitflow.muscles.subject_model import build_subject_model, write_subject_model


def main(snakemake) -> None:
    with rule_logging(snakemake) as log:
        result = build_subject_model(snakemake.params.subject, snakemake.params.settings, base_dir=".")
        write_subject_model(result, snakemake.output.model, snakemake.output.muscles, snakemake.output.parameters)
        log.info("%s: scaling %s, %d independent coordinates, %.3f kg, %d muscles (%s)", result.model.name,
                 result.metadata["scaling"], len(result.model.independent), result.model.total_mass,
                 len(result.paths), result.metadata["max_isometric_force"])


main(snakemake)  # noqa: F821 - injected by Snakemake
