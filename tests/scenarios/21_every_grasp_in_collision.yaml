name: every_grasp_in_collision
description: "walls stand 1 cm around the target for good (no 2 cm finger fits beside it): every grasp is in collision, the tree looks again, then fails cleanly"
tree: ../../trees/pick_tabletop.yaml
scene: tabletop
seed: 3
target: nozzle
faults:
  - {device: world, kind: fence, gap: 0.01}
expect:
  status: FAILURE
  error: all_in_collision
  starts: {look/Observe: {min: 3, max: 3}}
  ends_at: observe
