name: depth_with_holes
description: "15% of the depth pixels read zero, in blobs: inpainting still gives a grasp"
tree: ../../trees/pick_tabletop.yaml
scene: tabletop
seed: 3
target: bar_clamp
faults:
  - {device: camera, kind: holes, fraction: 0.15}
expect:
  status: SUCCESS
  outcome: success
