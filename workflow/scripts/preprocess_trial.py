"""Rule preprocess_trial: one subject's raw trial -> trial.parquet, events.parquet, cycles.parquet."""

from _common import rule_logging

from gaitflow.signal.trial import preprocess_trial, write_preprocessed


def main(snakemake) -> None:
    with rule_logging(snakemake) as log:
        subject = snakemake.params.subject
        result = preprocess_trial(subject, snakemake.params.settings, base_dir=".")
        write_preprocessed(result, snakemake.output.trial, snakemake.output.events, snakemake.output.cycles)
        log.info(
            "%s/%s: %d samples %.3f-%.3f s, %d columns, %d events, %d cycles",
            subject["study"],
            subject["subject"],
            len(result.trial),
            result.trial["time"].iloc[0],
            result.trial["time"].iloc[-1],
            result.trial.shape[1],
            result.metadata["n_events"],
            result.metadata["n_cycles"],
        )


main(snakemake)  # noqa: F821 - injected by Snakemake
