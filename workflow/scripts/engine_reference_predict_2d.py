"""Rule predict_2d: the engine's predictive 2D half gait cycle -> solution.parquet (report in metadata)."""

from _common import rule_logging

from gaitflow.io import write_parquet
from gaitflow.studies.engine_reference.stages import run_predict_2d


def main(snakemake) -> None:
    with rule_logging(snakemake) as log:
        inp = snakemake.input
        out = run_predict_2d(inp.model, inp.coordinates, inp.grf, inp.loads, snakemake.params.settings)
        write_parquet(snakemake.output.solution, out.table, units=out.units, metadata=out.metadata)
        log.info("predict_2d: %s", out.metadata["solver"])
        log.info("gait quality: %s", out.metadata["gait_quality"])


main(snakemake)  # noqa: F821 - injected by Snakemake
