name: thermal-walls-4800
description: >-
  Thesis fig. 4.22: 4800 discs in 80 x 80 (phi = 0.589) between thermal walls
  T1 = 1 and T2 = 5, periodic in x, elastic (q = 0).
dimension: 2
box: [80.0, 80.0]
periodic: [true, false]
particles: {count: 4800, diameter: 1.0, mass: 1.0}
inelasticity: 0.0
walls:
  y_low:  {kind: thermal, temperature: 1.0}
  y_high: {kind: thermal, temperature: 5.0}
initial: {kind: lattice, temperature: 1.0, seed: 1}
time: {equilibrate: 100.0, end: 1100.0, snapshot_every: 0.1}
log_events: true
