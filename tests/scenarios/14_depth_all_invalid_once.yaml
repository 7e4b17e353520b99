name: depth_all_invalid_once
description: "one frame with no valid depth: rejected, and the next one used"
tree: ../../trees/pick_tabletop.yaml
scene: tabletop
seed: 3
target: nozzle
faults:
  - {device: camera, kind: invalid_depth, count: 1}
expect:
  status: SUCCESS
  outcome: success
  starts: {look/Observe: {min: 2}}
