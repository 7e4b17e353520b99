name: protective_stop_in_approach
description: "a protective stop half-way down the approach: the run stops there and says so"
tree: ../../trees/pick_tabletop.yaml
scene: tabletop
seed: 3
target: nozzle
faults:
  - {device: arm, kind: protective_stop, motion: 3, progress: 0.5}
expect:
  status: FAILURE
  error: protective_stop
  node: ApproachGrasp
