name: depth_all_invalid_always
description: "depth is never valid: a camera fault, the arm at its observation pose"
tree: ../../trees/pick_tabletop.yaml
scene: tabletop
seed: 3
target: nozzle
faults:
  - {device: camera, kind: invalid_depth}
expect:
  status: FAILURE
  error: camera_fault
  ends_at: observe
