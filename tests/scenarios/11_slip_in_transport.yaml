name: slip_in_transport
description: "the object slips out of the fingers on the way to the bin: the drop is seen at once and the pick retried"
tree: ../../trees/pick_tabletop.yaml
scene: tabletop
seed: 3
target: part_3
faults:
  - {device: gripper, kind: slip, after: 0.6, count: 1}
expect:
  status: SUCCESS
  outcome: success
  starts: {close: {min: 2}}
