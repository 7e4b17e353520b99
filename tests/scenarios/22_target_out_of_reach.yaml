name: target_out_of_reach
description: "the target is pushed beyond the arm's reach: no grasp is reachable, and the run fails cleanly"
tree: ../../trees/pick_tabletop.yaml
scene: tabletop
seed: 3
target: vase
faults:
  - {device: world, kind: target_moved, at: 0.0, offset: [0.0, 0.0]}
expect:
  status: FAILURE
  error: no_ik_solution
