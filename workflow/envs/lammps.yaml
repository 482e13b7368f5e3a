# For `snakemake --sdm conda`: granpost with its lammps extra (the LAMMPS and MPICH wheels from
# PyPI), installed from this checkout, for the cross-check's rules.
channels:
  - conda-forge
dependencies:
  - python=3.11
  - pip
  - pip:
      - -e ../..[lammps]
