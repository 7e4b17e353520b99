name: stage_never_finishes_once
description: "the arm's first trajectory never starts: the attempt times out and the next one succeeds"
tree: ../../trees/pick_tabletop.yaml
scene: tabletop
seed: 3
target: nozzle
faults:
  - {device: arm, kind: lag, delay: 1.0e+9, count: 1}
expect:
  status: SUCCESS
  outcome: success
  starts: {attempt_time: {min: 2}}
