"""Rule inverse_kinematics: trial.parquet + model.json -> ik.parquet."""

from _common import rule_logging

from gaitflow.io import write_parquet
from gaitflow.kinematics.stages import run_inverse_kinematics


def main(snakemake) -> None:
    with rule_logging(snakemake) as log:
        tasks = snakemake.input.tasks[0] if len(snakemake.input.tasks) else None
        out = run_inverse_kinematics(snakemake.input.trial, snakemake.input.model, snakemake.params.settings, tasks)
        write_parquet(snakemake.output.ik, out.table, units=out.units, metadata=out.metadata)
        log.info("IK from %s: %d frames; solver %s", out.metadata["source"], len(out.table),
                 out.metadata.get("solver", {}))


main(snakemake)  # noqa: F821 - injected by Snakemake
