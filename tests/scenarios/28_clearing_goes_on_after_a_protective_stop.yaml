name: clearing_goes_on_after_a_protective_stop
description: "clearing two objects, the first approach meets something and the arm stops: the pick fails, the next one unlocks the arm, backs out and goes on, and the table ends clear"
tree: ../../trees/clear_table.yaml
scene: tabletop
seed: 3
classes: [vase, nozzle]
max_time: 150
faults:
  - {device: arm, kind: protective_stop, motion: 3, progress: 0.5}
expect:
  status: SUCCESS
  ends_at: observe
  starts: {UnlockStop: {min: 1, max: 1}}
