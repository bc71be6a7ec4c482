"""Rule scale_model: the subject's OpenSim model, scaled as its data allow -> model.json."""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
from _common import rule_logging  # noqa: E402

from gaitflow.model.stages import build_subject_model  # noqa: E402


def main(snakemake) -> None:  # noqa: ANN001 - the Snakemake script object
    with rule_logging(snakemake) as log:
        model, meta = build_subject_model(snakemake.params.subject, snakemake.params.settings, base_dir=".")
        model.save(snakemake.output.model)
        log.info("%s: %s, %d independent coordinates, %.3f kg", model.name, meta["scaling"],
                 len(model.independent), model.total_mass)


main(snakemake)  # noqa: F821 - injected by Snakemake
