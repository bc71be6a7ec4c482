"""Rule force_sharing_frames: geometry, ID, IK, events, Hill parameters -> frames.parquet."""

from _common import rule_logging

from gaitflow.io import write_parquet
from gaitflow.studies.force_sharing.stages import run_frames


def main(snakemake) -> None:
    with rule_logging(snakemake) as log:
        inp = snakemake.input
        out = run_frames(inp.geometry, inp.id, inp.ik, inp.events, inp.muscles, inp.surrogates, inp.cycles,
                         snakemake.params.settings, snakemake.wildcards.subject)
        write_parquet(snakemake.output.frames, out.table, units=out.units, metadata=out.metadata)
        log.info("%d frames of %d cycles, %d muscles; EMG of %s", len(out.table), len(out.metadata["cycles"]),
                 len(out.metadata["muscles"]), out.metadata["emg_muscles"])


main(snakemake)  # noqa: F821 - injected by Snakemake
