"""Rule adaptive_ioc_bilevel: the gradient bilevel IOC of one participant and initialisation ->
iteration log and final prediction."""

from _common import rule_logging

from gaitflow.io import read_parquet, write_parquet
from gaitflow.studies.adaptive_ioc.bilevel import run_bilevel


def main(snakemake) -> None:
    with rule_logging(snakemake) as log:
        p = snakemake.params

        def progress(row: dict) -> None:
            weights = " ".join(f"{row[f'w{i}']:.4f}" for i in range(1, 5))
            log.info("iteration %d: w = [%s] fitness %.5f (%s), %d inner + %d sensitivity solves, %.1f s",
                     row["iteration"], weights, row["fitness"], row["status"], row["inner_solves"],
                     row["sensitivity_solves"], row["elapsed_s"])

        inputs = dict(snakemake.input)
        start = None
        if "ioc_result" in inputs:  # bilevel.start: adaptive_ioc, from the adaptive IOC's identified weights
            _, ioc_meta = read_parquet(inputs.pop("ioc_result"))
            start = {"method": "adaptive_ioc", "weights": ioc_meta["weights"], "solves": int(ioc_meta["dc_solves"])}
            log.info("start: the adaptive IOC's weights %s (%d solves)", start["weights"], start["solves"])
        out = run_bilevel(p.kind, inputs, p.subject, p.settings, start["weights"] if start else p.initial_weights,
                          p.true_weights, progress=progress, start=start)
        for path, part in ((snakemake.output.log, out.log), (snakemake.output.solution, out.solution)):
            write_parquet(path, part.table, units=part.units, metadata=part.metadata)
        meta = out.solution.metadata
        log.info("bilevel %s: weights %s, rmse_sum %.5f, %d inner + %d sensitivity solves, %.1f s (%s)",
                 snakemake.wildcards.subject, meta["weights"], meta["errors"]["rmse_sum"], meta["dc_solves"],
                 meta["sensitivity_solves"], meta["wall_s"], meta["bilevel_status"])


main(snakemake)  # noqa: F821 - injected by Snakemake
