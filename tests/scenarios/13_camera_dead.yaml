name: camera_dead
description: "the camera gives no frame at all: a camera fault, and the arm never moves"
tree: ../../trees/pick_tabletop.yaml
scene: tabletop
seed: 3
target: nozzle
faults:
  - {device: camera, kind: dropped_frame}
expect:
  status: FAILURE
  error: camera_fault
  ends_at: observe
