name: few-discs-12
description: >-
  Thesis chapter 5: 12 discs in a 4 x 4 box (phi = 0.589), thermal walls T1 = 1
  and T2 = 2, periodic in x, alpha = 0.98 (q = 0.01), snapshots every 0.01.
dimension: 2
box: [4.0, 4.0]
periodic: [true, false]
particles: {count: 12, diameter: 1.0, mass: 1.0}
restitution: 0.98
walls:
  y_low:  {kind: thermal, temperature: 1.0}
  y_high: {kind: thermal, temperature: 2.0}
initial: {kind: lattice, temperature: 1.0, seed: 1}
time: {equilibrate: 100.0, end: 1100.0, snapshot_every: 0.01}
log_events: true
