name: thermal-walls-300-q010
description: >-
  Thesis chapter 4: 300 discs (phi = 0.589) between thermal walls T1 = 1 (bottom)
  and T2 = 1 (top), periodic in x, q = 0.1 (appendix B, elastic/inelastic split).
dimension: 2
box: [20.0, 20.0]
periodic: [true, false]
particles: {count: 300, diameter: 1.0, mass: 1.0}
inelasticity: 0.1
walls:
  y_low:  {kind: thermal, temperature: 1.0}
  y_high: {kind: thermal, temperature: 1.0}
initial: {kind: lattice, temperature: 1.0, seed: 1}
time: {equilibrate: 100.0, end: 1100.0, snapshot_every: 0.1}
log_events: true
collapse: {tc: 0.0, max_events_per_particle_per_time: 1.0e6}
