"""Rule force_sharing_report: frames + identified weights/predictions -> the dataset's tables and figures."""

from pathlib import Path

import pandas as pd
from _common import rule_logging

from gaitflow.io import read_parquet
from gaitflow.studies.force_sharing.report import write_report


def main(snakemake) -> None:
    with rule_logging(snakemake) as log:
        frames, meta = read_parquet(snakemake.input.frames)
        predictions: dict[str, list[pd.DataFrame]] = {}
        for path in snakemake.input.predictions:
            table, pmeta = read_parquet(path)
            predictions.setdefault(pmeta["reference"], []).append(table)
        weights = [read_parquet(p)[0] for p in snakemake.input.weights]
        merged = {ref: pd.concat(parts, ignore_index=True) for ref, parts in predictions.items()}
        out_dir = Path(snakemake.output[0]).parent
        subject = snakemake.wildcards.subject
        kind = "SYNTHETIC" if snakemake.params.main_reference != "measured" else "measured"
        tables = write_report(out_dir, frames, meta, merged, weights, main_reference=snakemake.params.main_reference,
                              title=f"{subject} ({kind} reference forces)")
        log.info("table_weights:\n%s", tables["table_weights"].to_string())


main(snakemake)  # noqa: F821 - injected by Snakemake
