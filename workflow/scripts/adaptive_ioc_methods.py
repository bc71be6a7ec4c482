"""Rule adaptive_ioc_methods: table_methods.csv|md, the adaptive-reference IOC, the GA and the
gradient bilevel IOC per participant and start (weight error where the weights are known), and
the bilevel's weights with their intervals: table_weight_intervals.csv|md, fig_weight_intervals.png."""

from pathlib import Path

from _common import rule_logging

from gaitflow.io import read_parquet
from gaitflow.studies.adaptive_ioc.bilevel import methods_table
from gaitflow.studies.adaptive_ioc.intervals import interval_table, write_intervals


def main(snakemake) -> None:
    with rule_logging(snakemake) as log:
        p = snakemake.params
        rows = []
        for item in p.files:  # {subject, init, method, path}
            _, meta = read_parquet(item["path"])
            rows.append({**item, "metadata": meta, "true_weights": p.true_weights.get(item["subject"])})
        table = methods_table(rows)
        table.to_csv(snakemake.output.csv, index=False)
        md = (f"Run: {p.run}. SYNTHETIC participants (references predicted with known weights).\n\n"
              + table.to_markdown(index=False, floatfmt=".4g") + "\n")
        Path(snakemake.output.md).write_text(md)
        log.info("table_methods: %d rows", len(table))
        intervals = interval_table([r for r in rows if r["method"] == "gradient_bilevel"])
        header = (f"# Gradient bilevel IOC: identified weights and their intervals\n\nRun: {p.run}. "
                  "SYNTHETIC participants (references predicted with known weights). laplace_residual: noise "
                  "from the fit's residuals; laplace_noise / bootstrap_noise: at the reference noise "
                  "studies.adaptive_ioc.bilevel.noise.\n\n")
        # the rule's three interval outputs are the files write_intervals names in their folder
        write_intervals(intervals, Path(snakemake.output.intervals_csv).parent, header=header)
        log.info("table_weight_intervals: %d rows", len(intervals))


main(snakemake)  # noqa: F821 - injected by Snakemake
