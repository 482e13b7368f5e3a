# Tiny end-to-end case for `make test`: the same systems, a few time units each.
runs:
  main: {scene: thermal-walls-300, set: {time.equilibrate: 2.0, time.end: 6.0}}
  elastic: {scene: thermal-walls-300-elastic, set: {time.equilibrate: 2.0, time.end: 4.0}, seeds: [1, 2]}
  equal_elastic: {scene: thermal-walls-300-equal-elastic, set: {time.equilibrate: 2.0, time.end: 4.0}}
  q010: {scene: thermal-walls-300-q010, set: {time.equilibrate: 2.0, time.end: 4.0}}
  large:
    scene: thermal-walls-4800
    set: {time.equilibrate: 0.5, time.end: 1.0, time.snapshot_every: 0.25}
    quantities: fields,temperature
  equal: {scene: thermal-walls-300-equal, set: {time.equilibrate: 2.0, time.end: 4.0}}
  equal_long:
    scene: thermal-walls-300-equal
    set: {time.equilibrate: 2.0, time.end: 42.0, time.snapshot_every: 0.2, log_events: false}
    cells: [1, 5]
    quantities: fields,temperature
  periodic:        # fig. 4.31 b: 250 elastic discs, phi = 0.5, fully periodic (per-cell Green-Kubo against cell size)
    scene: periodic-elastic-2d
    set: {time.equilibrate: 2.0, time.end: 22.0, particles.count: 250, box: [19.8166, 19.8166], time.snapshot_every: 0.1}
    cells: [1, 1]
    quantities: fields
  periodic_long:
    scene: periodic-elastic-2d
    set: {time.equilibrate: 2.0, time.end: 42.0, particles.count: 250, box: [19.8166, 19.8166], time.snapshot_every: 0.2,
          log_events: false, snapshot_precision: float32}
    cells: [1, 1]
    quantities: fields
  vibrated:
    scene: vibrated-box-400
    set: {time.equilibrate: 2.0, time.end: 4.0}
    cells: [5, 5, 1]
  few:
    scene: few-discs-12
    set: {time.equilibrate: 1.0, time.end: 2.0}
    cells: [3, 3]
structure: {runs: [main, vibrated], kmax: 4.0}
crosscheck: {run: main, contact_times: [0.01, 0.005], blocks: 4, rows: 5}
cells: [5, 5]
quantities: fields,balance,temperature,pressure,heat_flux,viscosity
chunks: 2
pressure_grids: [3, 6]
# fig. 4.31 b: the run periodic on n x n cells
gk_grids: [1, 4]
dt_steps: [1, 2]
