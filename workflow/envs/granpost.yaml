# For `snakemake --sdm conda`: granpost and its dependencies from PyPI, installed from
# this checkout.  Without --sdm conda the rules run in the current environment (.venv).
channels:
  - conda-forge
dependencies:
  - python=3.11
  - pip
  - pip:
      - -e ../..
