$schema: "http://json-schema.org/draft-07/schema#"
description: granpost workflow configuration
type: object
properties:
  scenes:
    type: array
    description: embedded scene names (granpost scenes) or scene YAML paths
    items: {type: string}
    minItems: 1
  overrides:
    type: object
    description: per scene, dotted-path overrides (e.g. time.end) applied before simulating
    additionalProperties:
      type: object
required: [scenes]
additionalProperties: false
