# Full-size studies (published sizes). Use: snakemake --configfile config/full.yaml
# Only the keys that differ from config/config.yaml are given; the rest keep their values.
preprocess:
  rate_hz: 100.0
muscles:
  frame_step: 1
  samples: 500
studies:
  tracking_formulations:
    enabled: true
  force_sharing:
    enabled: true
  adaptive_ioc:
    enabled: true
