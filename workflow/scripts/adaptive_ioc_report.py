"""Rule adaptive_ioc_report: the adaptive-IOC study's tables and figures."""

from pathlib import Path

from _common import rule_logging

from gaitflow.studies.adaptive_ioc.report import write_report


def main(snakemake) -> None:
    with rule_logging(snakemake) as log:
        inp = snakemake.input
        written = write_report(
            synthetic=list(inp.synthetic), cohort_ioc=list(inp.cohort_ioc), cohort_ga=list(inp.cohort_ga),
            cohort_references=list(inp.cohort_references), measured=list(inp.measured),
            measured_references=list(inp.measured_references), anthropometrics=snakemake.params.anthropometrics,
            weights_csv=snakemake.output.weights, out_dir=Path(snakemake.output.tables[0]).parent,
            eta_grid=getattr(inp, "eta_grid", None))
        log.info("adaptive_ioc report: %s", ", ".join(str(p) for p in written))


main(snakemake)  # noqa: F821 - injected by Snakemake
