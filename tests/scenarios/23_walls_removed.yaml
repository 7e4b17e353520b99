name: walls_removed
description: "walls stand around the target for 0.1 s: the first grasps are all in collision, the next observation, after they are gone, finds a clear grasp"
tree: ../../trees/pick_tabletop.yaml
scene: tabletop
seed: 3
target: nozzle
faults:
  - {device: world, kind: fence, duration: 0.1}
expect:
  status: SUCCESS
  outcome: success
  starts: {FilterCollisions: {min: 2}}
