name: detection_misses_always
description: "the detector never finds the target: a clean failure, the arm at its observation pose"
tree: ../../trees/pick_tabletop.yaml
scene: tabletop
seed: 3
target: nozzle
faults:
  - {device: detector, kind: miss}
expect:
  status: FAILURE
  error: detection_miss
  node: Detect
  ends_at: observe
  starts: {look/Detect: {min: 6, max: 6}}
