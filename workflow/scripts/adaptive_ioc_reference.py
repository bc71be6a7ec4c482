"""Rule adaptive_ioc_reference: a participant's reference gait (synthetic or measured) -> reference.parquet."""

from _common import rule_logging

from gaitflow.io import write_parquet
from gaitflow.studies.adaptive_ioc.walking import run_reference, stage_units


def main(snakemake) -> None:  # noqa: ANN001 - the Snakemake script object
    with rule_logging(snakemake) as log:
        p = snakemake.params
        out = run_reference(p.kind, dict(snakemake.input), p.subject, p.settings, p.true_weights)
        out.metadata["stage_version"] = p.stage_version
        write_parquet(snakemake.output.reference, out.table, units=stage_units(out.table), metadata=out.metadata)
        log.info("reference %s (%s): %s; timings %s", snakemake.wildcards.subject, out.metadata["source"],
                 {k: (v["status"], v["iterations"]) for k, v in out.metadata["reports"].items()},
                 {k: round(v, 1) for k, v in out.metadata["timings"].items()})


main(snakemake)  # noqa: F821 - injected by Snakemake
