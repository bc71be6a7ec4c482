# Conda environment for `snakemake --use-conda` users. The pip section pins the same versions as
# envs/requirements.txt (the source of truth, verified to install with Python 3.11).
name: gaitflow
channels:
  - conda-forge
  - nodefaults
dependencies:
  - python=3.11
  - pip
  - pip:
      - -r requirements.txt
      - -e ..
