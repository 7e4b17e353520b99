name: protective_stop_while_planning
description: "the arm stops itself while the 6-DoF tree plans (a slow planner: 4 s a stage): the tree ends the attempt at the next tick, with the planning cancelled and nothing moved"
tree: ../../trees/pick_printer.yaml
scene: printer
seed: 3
target: vase
latency: {generate: 4.0}
faults:
  - {device: arm, kind: protective_stop, motion: 0, at: 6.0}
expect:
  status: FAILURE
  error: protective_stop
  node: watch_arm
  reaction_ticks: 1
