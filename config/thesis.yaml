# The thesis's run lengths: t = 100...1100, dt = 0.1 (10 000 intervals) for the thermal
# walls, dt = 0.01 for the few discs.  Hours on a workstation: use a cluster
# (profiles/slurm) and split the coarse-graining into time chunks.
runs:
  main: {scene: thermal-walls-300}
  elastic: {scene: thermal-walls-300-elastic}
  equal_elastic: {scene: thermal-walls-300-equal-elastic}
  q010: {scene: thermal-walls-300-q010}
  large:
    scene: thermal-walls-4800
    quantities: fields,temperature
  equal:
    scene: thermal-walls-300-equal
  equal_long:  # fig. 4.31's transverse-current viscosity and profile: the same system, snapshots only
    scene: thermal-walls-300-equal
    set: {time.snapshot_every: 0.2, log_events: false, snapshot_precision: float32}
    cells: [1, 19]
    quantities: fields,temperature
  periodic:        # fig. 4.31 b: 250 elastic discs, phi = 0.5, fully periodic (per-cell Green-Kubo against cell size)
    scene: periodic-elastic-2d
    set: {time.equilibrate: 20.0, time.end: 1020.0, particles.count: 250, box: [19.8166, 19.8166], time.snapshot_every: 0.1}
    cells: [1, 1]
    quantities: fields
  periodic_long:   # fig. 4.31 c: the viscosity profile of a uniform fluid (snapshots only)
    scene: periodic-elastic-2d
    set: {time.equilibrate: 20.0, time.end: 3220.0, particles.count: 250, box: [19.8166, 19.8166], time.snapshot_every: 0.2,
          log_events: false, snapshot_precision: float32}
    cells: [1, 1]
    quantities: fields
  vibrated:
    scene: vibrated-box-400
    set: {time.end: 1099.9}  # 9 999 intervals from t = 100, as the thesis
    cells: [19, 19, 1]
  few:
    scene: few-discs-12
    cells: [3, 3]
cells: [19, 19]
quantities: fields,balance,temperature,pressure,heat_flux,viscosity
chunks: 10
pressure_grids: [3, 6, 9, 12, 18]
# fig. 4.31 b: the run periodic on n x n cells
gk_grids: [1, 2, 4, 8, 19]
dt_steps: [1, 2, 4, 8, 16]
