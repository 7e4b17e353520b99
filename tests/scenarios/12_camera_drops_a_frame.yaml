name: camera_drops_a_frame
description: "the camera drops one frame: the tree looks again"
tree: ../../trees/pick_tabletop.yaml
scene: tabletop
seed: 3
target: nozzle
faults:
  - {device: camera, kind: dropped_frame, count: 1}
expect:
  status: SUCCESS
  outcome: success
  starts: {look/Observe: {min: 2}}
