name: slips_every_time
description: "the object slips out of the fingers on every pick: a bounded number of attempts, then a clean failure"
tree: ../../trees/pick_tabletop.yaml
scene: tabletop
seed: 3
target: part_3
faults:
  - {device: gripper, kind: slip, after: 0.5}
expect:
  status: FAILURE
  error: slip
  starts: {close: {min: 3, max: 3}}
