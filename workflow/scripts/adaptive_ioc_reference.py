"""Rule adaptive_ioc_reference: a participant's reference gait (synthetic or measured) -> reference.parquet."""

from _common import rule_logging

from gaitflow.io import write_parquet
from gaitflow.studies.adaptive_ioc.stages import run_reference


def main(snakemake) -> None:
    with rule_logging(snakemake) as log:
        p = snakemake.params
        out = run_reference(p.kind, dict(snakemake.input), p.subject, p.settings, p.true_weights)
        write_parquet(snakemake.output.reference, out.table, units=out.units, metadata=out.metadata)
        log.info("reference %s (%s): %s; timings %s", snakemake.wildcards.subject, out.metadata["source"],
                 {k: (v["status"], v["iterations"]) for k, v in out.metadata["reports"].items()},
                 {k: round(v, 1) for k, v in out.metadata["timings"].items()})


main(snakemake)  # noqa: F821 - injected by Snakemake
