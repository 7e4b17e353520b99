name: stage_never_finishes
description: "no trajectory ever starts: every attempt times out, and the run fails with the timeout"
tree: ../../trees/pick_tabletop.yaml
scene: tabletop
seed: 3
target: vase
faults:
  - {device: arm, kind: lag, delay: 1.0e+9}
expect:
  status: FAILURE
  error: timeout
  starts: {attempt_time: {min: 3, max: 3}}
