"""Rule muscle_geometry: model + muscles + ik.parquet -> geometry.parquet, surrogates.json, fit table."""

from _common import rule_logging

from gaitflow.muscles.stages import run_muscle_geometry, write_muscle_geometry


def main(snakemake) -> None:
    with rule_logging(snakemake) as log:
        result = run_muscle_geometry(snakemake.input.model, snakemake.input.muscles, snakemake.input.ik,
                                     snakemake.params.settings)
        write_muscle_geometry(result, snakemake.output.geometry, snakemake.output.surrogates, snakemake.output.fit)
        log.info("%d muscles over %d frames; surrogate length RMS max %.2e m", len(result.polynomials),
                 len(result.geometry), result.fit["length_rms_m"].max())


main(snakemake)  # noqa: F821 - injected by Snakemake
