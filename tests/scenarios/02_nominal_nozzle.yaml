name: nominal_nozzle
description: "the nozzle, nothing injected"
tree: ../../trees/pick_tabletop.yaml
scene: tabletop
seed: 3
target: nozzle
faults: []
expect:
  status: SUCCESS
  outcome: success
