name: periodic-elastic-2d
description: >-
  Validation: 1000 elastic hard discs, fully periodic, phi = 0.5 (Henderson's
  equation of state, viscosity).
dimension: 2
box: [39.63327297606011, 39.63327297606011]
periodic: [true, true]
particles: {count: 1000, diameter: 1.0, mass: 1.0}
restitution: 1.0
initial: {kind: lattice, temperature: 1.0, seed: 1}
time: {equilibrate: 10.0, end: 110.0, snapshot_every: 1.0}
log_events: true
