name: detection_misses_once
description: "the detector misses once; the retry sees the target"
tree: ../../trees/pick_tabletop.yaml
scene: tabletop
seed: 3
target: nozzle
faults:
  - {device: detector, kind: miss, count: 1}
expect:
  status: SUCCESS
  outcome: success
  starts: {look/Detect: {min: 2}}
