name: low_light
description: "the light drops to a quarter: the detector, trained on varied light, still finds the target"
tree: ../../trees/pick_tabletop.yaml
scene: tabletop
seed: 3
target: nozzle
faults:
  - {device: world, kind: light, level: 0.25}
expect:
  status: SUCCESS
  outcome: success
