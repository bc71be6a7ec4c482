"""Rule track_3d: the engine's full-body tracking reference problem -> solution.parquet (report in metadata)."""

from _common import rule_logging

from gaitflow.io import write_parquet
from gaitflow.studies.engine_reference.stages import run_track_3d


def main(snakemake) -> None:
    with rule_logging(snakemake) as log:
        inp = snakemake.input
        out = run_track_3d(inp.model, [inp.geometry, inp.forces], inp.ik, inp.id, inp.trial, inp.events,
                           snakemake.params.settings)
        write_parquet(snakemake.output.solution, out.table, units=out.units, metadata=out.metadata)
        log.info("track_3d: %s", {k: v for k, v in out.metadata["solver"].items() if k != "coordinate_rms"})


main(snakemake)  # noqa: F821 - injected by Snakemake
