"""Rule inverse_dynamics: ik.parquet + trial.parquet + model.json -> id.parquet, residuals.parquet."""

from _common import rule_logging

from gaitflow.io import write_parquet
from gaitflow.kinematics.stages import run_inverse_dynamics


def main(snakemake) -> None:
    with rule_logging(snakemake) as log:
        forces, residuals = run_inverse_dynamics(snakemake.input.ik, snakemake.input.trial, snakemake.input.model,
                                                 snakemake.params.settings)
        write_parquet(snakemake.output.id, forces.table, units=forces.units, metadata=forces.metadata)
        write_parquet(snakemake.output.residuals, residuals.table, units=residuals.units, metadata=residuals.metadata)
        log.info("ID: %d frames; pelvis residual RMS %s", len(forces.table), residuals.metadata["residual_rms"])


main(snakemake)  # noqa: F821 - injected by Snakemake
