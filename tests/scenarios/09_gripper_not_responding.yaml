name: gripper_not_responding
description: "the gripper ignores its commands from the start: a gripper fault before the arm leaves the observation pose"
tree: ../../trees/pick_tabletop.yaml
scene: tabletop
seed: 3
target: nozzle
faults:
  - {device: gripper, kind: no_response}
expect:
  status: FAILURE
  error: gripper_fault
  node: open_for_grasp
  ends_at: observe
