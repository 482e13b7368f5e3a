name: vibrated-box-400
description: >-
  Thesis chapter 7 and appendix B: 400 spheres in a shallow box 20 x 20 with plates 1.85
  apart (box[2] = 1.87: each plate of amplitude A = 0.01 sweeps [0, 2A] inside its face),
  periodic in x and y, floor and ceiling vibrating together (A = 0.01, omega = 10, elastic,
  A omega^2 / g = 1), gravity g = 1, q = 0.02 (alpha = 0.96). The thesis quotes phi = 0.566;
  400 spheres of diameter 1 between plates 1.85 apart fill phi = 0.283.
dimension: 3
box: [20.0, 20.0, 1.87]
periodic: [true, true, false]
particles: {count: 400, diameter: 1.0, mass: 1.0}
inelasticity: 0.02
gravity: 1.0
walls:
  z_low:  {kind: vibrating, amplitude: 0.01, omega: 10.0, phase: 0.0, restitution: 1.0}
  z_high: {kind: vibrating, amplitude: 0.01, omega: 10.0, phase: 0.0, restitution: 1.0}
initial: {kind: disordered, temperature: 1.0, seed: 1}
time: {equilibrate: 100.0, end: 1100.0, snapshot_every: 0.1}
log_events: true
