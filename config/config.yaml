# granpost workflow, embedded default configuration.
# The thesis's systems (docs/scenes.md) with shorter runs than the thesis's
# t = 100...1100 (config/thesis.yaml has those), so that `make demo` draws every figure
# in a few minutes on 2 cores.  Keys are validated by workflow/schemas/config.schema.yaml.

# One simulation per entry: an embedded scene (`granpost scenes`) or a scene YAML path,
# with dotted-key overrides (as `granpost simulate --set`).  `seeds: [1, 2, 3]` makes
# independent runs NAME_s1, NAME_s2, ... (one job each); the figures read the first.
runs:
  main:            # thesis ch. 4: 300 discs, walls T1 = 1 (bottom), T2 = 5 (top), q = 0.01
    scene: thermal-walls-300
    set: {time.equilibrate: 50.0, time.end: 150.0}
  elastic:         # fig. 4.21a: q = 0
    scene: thermal-walls-300-elastic
    set: {time.equilibrate: 50.0, time.end: 150.0}
  equal_elastic:   # figs. 4.12-4.20 (the balances), 4.21b: T1 = T2 = 1, q = 0
    scene: thermal-walls-300-equal-elastic
    set: {time.equilibrate: 50.0, time.end: 150.0}
  q010:            # fig. 4.23: q = 0.1
    scene: thermal-walls-300-q010
    set: {time.equilibrate: 50.0, time.end: 150.0}
  large:           # fig. 4.22: 4800 discs in 80 x 80 (the profile is steady within 2 % from t ~ 300)
    scene: thermal-walls-4800
    set: {time.equilibrate: 300.0, time.end: 400.0, time.snapshot_every: 0.5, log_events: false}
    quantities: fields,temperature
  equal:           # figs. 4.23, 4.25-4.31 and appendix B (B.1, B.2): walls T1 = T2 = 1, q = 0.01
    scene: thermal-walls-300-equal
    set: {time.equilibrate: 50.0, time.end: 150.0}
  equal_long:      # fig. 4.31: the channel's transverse-current viscosity and profile (snapshots only, rows)
    scene: thermal-walls-300-equal
    set: {time.equilibrate: 50.0, time.end: 4050.0, time.snapshot_every: 0.2, log_events: false, snapshot_precision: float32}
    cells: [1, 19]
    quantities: fields,temperature
  periodic:        # fig. 4.31 b: 250 elastic discs, phi = 0.5, fully periodic (per-cell Green-Kubo against cell size)
    scene: periodic-elastic-2d
    set: {time.equilibrate: 20.0, time.end: 420.0, particles.count: 250, box: [19.8166, 19.8166], time.snapshot_every: 0.1}
    cells: [1, 1]
    quantities: fields
  periodic_long:   # fig. 4.31 c: the viscosity profile of a uniform fluid (the periodic system, snapshots only)
    scene: periodic-elastic-2d
    set: {time.equilibrate: 20.0, time.end: 3220.0, particles.count: 250, box: [19.8166, 19.8166], time.snapshot_every: 0.2,
          log_events: false, snapshot_precision: float32}
    cells: [1, 1]
    quantities: fields
  vibrated:        # thesis ch. 7, appendix B: 400 spheres, plates vibrating, g = 1 (steady from t ~ 30)
    scene: vibrated-box-400
    set: {time.equilibrate: 50.0, time.end: 150.0}
    cells: [19, 19, 1]
  few:             # thesis ch. 5: 12 discs in 4 x 4, walls T1 = 1, T2 = 2
    scene: few-discs-12
    set: {time.equilibrate: 10.0, time.end: 60.0}
    cells: [3, 3]

# the LAMMPS soft-sphere cross-check (docs/lammps.md): the run's scene and window in LAMMPS at
# each contact time t_c (one job each; ~0.04-0.14 s per time unit for 300 discs at these t_c)
crosscheck:
  run: main
  contact_times: [0.01, 0.005, 0.0025]
  blocks: 8

# the static structure factor (thesis appendix C) of these runs, up to |k| = kmax, one panel each
structure:
  runs: [main, vibrated]
  kmax: 10.0

# cells of the coarse-graining (per run `cells` overrides it)
cells: [19, 19]
# what each run is coarse-grained into (per run `quantities` overrides it)
quantities: fields,balance,temperature,pressure,heat_flux,viscosity
# independent time chunks per coarse-graining (one job each, joined by granpost.combine)
chunks: 1
# fig. 4.25: the run equal on n x n cells
pressure_grids: [3, 6, 9, 12, 18]
# figs. 4.13, 4.17, 4.20: the run equal_elastic coarse-grained every k-th snapshot (dt = k x 0.1)
# fig. 4.31 b: the run periodic on n x n cells
gk_grids: [1, 2, 4, 8, 19]
dt_steps: [1, 2, 4, 8]
