$schema: "https://json-schema.org/draft/2020-12/schema"
description: granpost workflow configuration (config/config.yaml)
type: object
$defs:
  cells:
    type: array
    items: {type: integer, minimum: 1}
    minItems: 2
    maxItems: 3
  quantities:
    type: string
    pattern: "^(fields|balance|temperature|pressure|heat_flux|viscosity)(,(fields|balance|temperature|pressure|heat_flux|viscosity))*$"
properties:
  runs:
    type: object
    description: one simulation per entry, named as the figures refer to it
    minProperties: 1
    additionalProperties:
      type: object
      properties:
        scene: {type: string, description: embedded scene name or scene YAML path}
        set: {type: object, description: dotted-key overrides of the scene}
        seeds:
          type: array
          description: independent runs NAME_s<seed> (initial.seed); the figures read the first
          items: {type: integer, minimum: 0}
          minItems: 1
        cells: {$ref: "#/$defs/cells"}
        quantities: {$ref: "#/$defs/quantities"}
      required: [scene]
      additionalProperties: false
  cells: {$ref: "#/$defs/cells"}
  quantities: {$ref: "#/$defs/quantities"}
  chunks: {type: integer, minimum: 1, default: 1}
  pressure_grids:
    type: array
    items: {type: integer, minimum: 1}
    minItems: 1
  gk_grids:
    type: array
    description: fig. 4.31 b, the run periodic on n x n cells for each n
    items: {type: integer, minimum: 1}
    minItems: 1
  dt_steps:
    type: array
    items: {type: integer, minimum: 1}
    minItems: 2
  crosscheck:
    type: object
    description: the LAMMPS soft-sphere cross-check of one run (docs/lammps.md)
    properties:
      run: {type: string, description: the configured run whose scene and window LAMMPS repeats, default: main}
      contact_times:
        type: array
        description: LAMMPS contact times t_c, one LAMMPS run each
        items: {type: number, exclusiveMinimum: 0}
        minItems: 1
      steps_per_contact: {type: integer, minimum: 10, default: 25}
      ranks: {type: integer, minimum: 1, default: 1, description: MPI ranks of each LAMMPS run (the rule's threads)}
      rows: {type: integer, minimum: 1, default: 19}
      blocks: {type: integer, minimum: 2, default: 8}
    required: [contact_times]
    additionalProperties: false
  structure:
    type: object
    description: the static structure factor (appendix C) of configured runs
    properties:
      runs: {type: array, items: {type: string}, minItems: 1}
      kmax: {type: number, exclusiveMinimum: 0, default: 10.0}
    required: [runs]
    additionalProperties: false
required: [runs, cells]
additionalProperties: false
