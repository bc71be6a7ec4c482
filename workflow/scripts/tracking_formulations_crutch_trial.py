"""Rule tracking_formulations_crutch_trial: a synthetic crutch-assisted trial (markers .trc, foot and
crutch reactions .mot, ExternalLoads .xml) from a tracking simulation of the source trial with
orthoses and crutches on, and its known coordinates."""

from pathlib import Path

from _common import rule_logging

from gaitflow.io import read_parquet, write_parquet
from gaitflow.model.osim import load_model
from gaitflow.studies.tracking_formulations.crutches import make_crutch_trial


def main(snakemake) -> None:
    with rule_logging(snakemake) as log:
        inp, params, out = snakemake.input, snakemake.params, snakemake.output
        trial, trial_meta = read_parquet(inp.trial)
        frames = {k: read_parquet(getattr(inp, k))[0] for k in ("events", "ik", "id", "residuals")}
        result = make_crutch_trial(load_model(inp.model), trial, trial_meta, frames["events"], frames["ik"],
                                   frames["id"], frames["residuals"], params.settings, params.solver,
                                   Path(out.markers).parent)
        write_parquet(out.coordinates, result.table, units=result.units, metadata=result.metadata)
        log.info("crutch trial: %s", result.metadata["solver"])


main(snakemake)  # noqa: F821 - injected by Snakemake
