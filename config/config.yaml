# Default configuration: short runs of the thesis's systems.
scenes:
  - thermal-walls-300
overrides:
  # shorter than the thesis (t = 100...1100) so that the default target is quick
  thermal-walls-300:
    time.end: 300.0
