name: arm_refuses_once
description: "the arm refuses to start one trajectory: the attempt is retried"
tree: ../../trees/pick_tabletop.yaml
scene: tabletop
seed: 3
target: nozzle
faults:
  - {device: arm, kind: refuse_start, at: 0.5, count: 1}
expect:
  status: SUCCESS
  outcome: success
  starts: {attempt_time: {min: 2}}
