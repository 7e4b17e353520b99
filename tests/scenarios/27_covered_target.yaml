name: covered_target
description: "the vase stands on the gear box, the target: the tree takes the vase to its bin first, looks again, then bins the gear box"
tree: ../../trees/pick_tabletop.yaml
scene: scenes/covered_gear_box.yaml
seed: 0
classes: [gear_box, vase, nozzle, part_3]
target: gear_box
max_time: 150
faults: []
expect:
  status: SUCCESS
  outcome: success
  ends_at: observe
  starts: {PickCoverer: {min: 1}}
  binned: [vase, gear_box]
