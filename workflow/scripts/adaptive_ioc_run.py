"""Rule adaptive_ioc_run: adaptive-reference IOC of one participant and initialisation ->
iteration log (Parquet, one row per iteration) and the final prediction."""

from _common import rule_logging

from gaitflow.io import read_parquet, write_parquet
from gaitflow.ioc.adaptive import iteration_message
from gaitflow.studies.adaptive_ioc.walking import iteration_units, run_ioc, stage_units


def main(snakemake) -> None:  # noqa: ANN001 - the Snakemake script object
    with rule_logging(snakemake) as log:
        p = snakemake.params

        def progress(row: dict) -> None:
            log.info("%s", iteration_message(row))

        eta = None  # the config's number, or the eta grid's choice
        if p.settings["ioc"]["eta"] == "auto":
            _, grid = read_parquet(snakemake.input.eta_grid)
            eta = float(grid["eta"])
            log.info("eta %g from the grid search (%s)", eta, snakemake.input.eta_grid)
        out = run_ioc(p.kind, dict(snakemake.input), p.subject, p.settings, p.initial_weights, p.max_iterations,
                      p.true_weights, progress=progress, eta=eta)
        out.metadata["stage_version"] = p.stage_version
        write_parquet(snakemake.output.log, out.log, units=iteration_units(out.log), metadata=out.metadata)
        write_parquet(snakemake.output.solution, out.table, units=stage_units(out.table), metadata=out.metadata)
        log.info("IOC %s: %s, weights %s, %d solves, %.1f s", snakemake.wildcards.subject, out.metadata["ioc_status"],
                 out.metadata["weights"], out.metadata["dc_solves"], out.metadata["wall_s"])


main(snakemake)  # noqa: F821 - injected by Snakemake
