"""Rule force_sharing_counterexample: the three-muscle counterexample -> counterexample.csv + figure."""

from _common import rule_logging

from gaitflow.io import atomic_path
from gaitflow.studies.force_sharing.counterexample import plot_counterexample, run_counterexample


def main(snakemake) -> None:
    with rule_logging(snakemake) as log:
        table, curve = run_counterexample(resolution=int(snakemake.params.settings["counterexample"]["resolution"]))
        with atomic_path(snakemake.output.table) as tmp:
            table.to_csv(tmp, index=False, float_format="%.6g")
        with atomic_path(snakemake.output.figure) as tmp:
            plot_counterexample(table, curve, tmp)
        log.info("counterexample:\n%s", table.to_string())


main(snakemake)  # noqa: F821 - injected by Snakemake
