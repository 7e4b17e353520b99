name: depth_with_holes
description: "30% of the depth pixels read zero, in blobs: inpainting still gives a grasp"
tree: ../../trees/pick_tabletop.yaml
scene: tabletop
seed: 3
target: vase
faults:
  - {device: camera, kind: holes, fraction: 0.3}
expect:
  status: SUCCESS
  outcome: success
