name: every_grasp_in_collision
description: "with the fingers opened wide the grasps of the crowded target all touch a neighbour: new observations, then a clean failure"
tree: ../../trees/pick_tabletop.yaml
scene: tabletop
seed: 3
target: vase
faults: []
expect:
  status: FAILURE
  error: all_in_collision
  starts: {look/Observe: {min: 3}}
