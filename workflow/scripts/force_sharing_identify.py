"""Rule force_sharing_identify: frames + reference -> weights and predictions of one reference and phase."""

from _common import rule_logging

from gaitflow.io import write_parquet
from gaitflow.studies.force_sharing.stages import run_identify


def main(snakemake) -> None:
    with rule_logging(snakemake) as log:
        w = snakemake.wildcards
        weights, predictions = run_identify(snakemake.input.frames, snakemake.input.reference, w.reference, w.phase,
                                            snakemake.params.settings)
        write_parquet(snakemake.output.weights, weights.table, units=weights.units, metadata=weights.metadata)
        write_parquet(snakemake.output.predictions, predictions.table, units=predictions.units,
                      metadata=predictions.metadata)
        cols = ["method", "rmse_n", "kkt_residual", "wall_time_s", "status"]
        log.info("%s %s:\n%s", w.reference, w.phase, weights.table[cols].to_string())


main(snakemake)  # noqa: F821 - injected by Snakemake
