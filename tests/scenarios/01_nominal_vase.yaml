name: nominal_vase
description: "the vase among others, nothing injected: picked and dropped in its bin"
tree: ../../trees/pick_tabletop.yaml
scene: tabletop
seed: 5
target: vase
faults: []
expect:
  status: SUCCESS
  outcome: success
  ends_at: observe
