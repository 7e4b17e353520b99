name: stage_never_finishes
description: "no trajectory ever starts: every attempt times out, and the run fails with the timeout"
tree: ../../trees/pick_tabletop.yaml
scene: tabletop
seed: 3
target: nozzle
params: {attempt_timeout: 20.0}
max_time: 150
faults:
  - {device: arm, kind: lag, delay: 1.0e+9}
expect:
  status: FAILURE
  error: timeout
  starts: {attempt_time: {min: 3, max: 3}}
