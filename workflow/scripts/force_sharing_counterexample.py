"""Rule force_sharing_counterexample: the three-muscle counterexample -> counterexample.csv + figure."""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
from _common import rule_logging  # noqa: E402

from gaitflow.io import atomic_path  # noqa: E402
from gaitflow.ioc.counterexample import plot_counterexample, run_counterexample  # noqa: E402


def main(snakemake) -> None:  # noqa: ANN001 - the Snakemake script object
    with rule_logging(snakemake) as log:
        table, curve = run_counterexample(resolution=int(snakemake.params.settings["counterexample"]["resolution"]))
        with atomic_path(snakemake.output.table) as tmp:
            table.to_csv(tmp, index=False, float_format="%.6g")
        with atomic_path(snakemake.output.figure) as tmp:
            plot_counterexample(table, curve, tmp)
        log.info("counterexample:\n%s", table.to_string())


main(snakemake)  # noqa: F821 - injected by Snakemake
