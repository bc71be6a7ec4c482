"""Rule adaptive_ioc_ga: the genetic-algorithm baseline of one participant -> evaluation log and
the best weights' prediction."""

from _common import rule_logging

from gaitflow.io import write_parquet
from gaitflow.studies.adaptive_ioc.walking import iteration_units, run_ga, stage_units


def main(snakemake) -> None:  # noqa: ANN001 - the Snakemake script object
    with rule_logging(snakemake) as log:
        p = snakemake.params

        def progress(row: dict) -> None:
            weights = " ".join(f"{row[f'w{i}']:.3f}" for i in range(1, 5))
            log.info("evaluation %d: w = [%s] fitness %.4f (%s), %d solves, %.1f s", row["evaluation"], weights,
                     row["fitness"], row["status"], row["solves"], row["elapsed_s"])

        out = run_ga(p.kind, dict(snakemake.input), p.subject, p.settings, progress=progress)
        out.metadata["stage_version"] = p.stage_version
        write_parquet(snakemake.output.log, out.log, units=iteration_units(out.log), metadata=out.metadata)
        write_parquet(snakemake.output.solution, out.table, units=stage_units(out.table), metadata=out.metadata)
        log.info("GA %s: weights %s, fitness %.4f, %d solves, %d generations, %.1f s", snakemake.wildcards.subject,
                 out.metadata["weights"], out.metadata["fitness"], out.metadata["dc_solves"],
                 out.metadata["generations"], out.metadata["wall_s"])


main(snakemake)  # noqa: F821 - injected by Snakemake
