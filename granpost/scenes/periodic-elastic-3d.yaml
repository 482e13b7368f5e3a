name: periodic-elastic-3d
description: >-
  Validation: 1000 elastic hard spheres, fully periodic, phi = 0.3
  (Carnahan-Starling equation of state, viscosity).
dimension: 3
box: [12.039980656902275, 12.039980656902275, 12.039980656902275]
periodic: [true, true, true]
particles: {count: 1000, diameter: 1.0, mass: 1.0}
restitution: 1.0
initial: {kind: lattice, temperature: 1.0, seed: 1}
time: {equilibrate: 10.0, end: 110.0, snapshot_every: 1.0}
log_events: true
