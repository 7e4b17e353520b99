name: target_outside_window
description: "the target is pushed to the edge of the view before the first frame: the camera realigns over it"
tree: ../../trees/pick_tabletop.yaml
scene: tabletop
seed: 3
target: nozzle
faults:
  - {device: world, kind: target_moved, at: 0.0, offset: [0.0, 0.29]}
expect:
  status: SUCCESS
  outcome: success
  starts: {Realign: {min: 1}}
