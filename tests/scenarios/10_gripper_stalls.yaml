name: gripper_stalls
description: "the fingers stall on the first command"
tree: ../../trees/pick_tabletop.yaml
scene: tabletop
seed: 3
target: nozzle
faults:
  - {device: gripper, kind: stall}
expect:
  status: FAILURE
  error: gripper_fault
