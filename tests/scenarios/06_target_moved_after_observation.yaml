name: target_moved_after_observation
description: "the target moves while the arm approaches it: the grasp closes on nothing, the tree looks again"
tree: ../../trees/pick_tabletop.yaml
scene: tabletop
seed: 3
target: nozzle
faults:
  - {device: world, kind: target_moved, at: 1.2, offset: [0.06, 0.0]}
expect:
  status: SUCCESS
  outcome: success
  starts: {look/Observe: {min: 2}}
