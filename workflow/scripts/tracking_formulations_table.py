"""Rule tracking_formulations_table: every run of one trial -> table_formulations.csv/.md, runs.csv
and the figures."""

from pathlib import Path

from _common import rule_logging

from gaitflow.io import atomic_path, read_parquet
from gaitflow.io.tables import write_markdown_table
from gaitflow.studies.tracking_formulations import report


def main(snakemake) -> None:
    with rule_logging(snakemake) as log:
        out = snakemake.output
        runs = {Path(p).stem: read_parquet(p) for p in snakemake.input.runs}
        rows = report.run_rows(runs)
        table = report.formulation_table(rows, runs, float(snakemake.params.settings["same_solution_tol"]))
        for path, text in ((out.csv, table.to_csv(index=False)), (out.runs, rows.to_csv(index=False))):
            with atomic_path(path) as tmp:
                Path(tmp).write_text(text)
        markdown = write_markdown_table(out.md, report.markdown_cells(table))
        for kind in ("coordinates", "reactions", "torques"):
            report.plot_versus_experiment(rows, runs, kind, getattr(out, kind))
        report.plot_convergence(rows, out.convergence)
        log.info("table:\n%s", markdown)


main(snakemake)  # noqa: F821 - injected by Snakemake
