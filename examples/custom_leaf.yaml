# The tree of examples/custom_leaf.py: NearestSurface is the example's own leaf,
# registered by the script before it loads this file (bt-grasp validate does not
# know it; the script does).
name: custom_leaf
description: Look from the observation pose and measure the nearest surface under the camera.
scene: tabletop
root:
  sequence: measure
  children:
    - behaviour: MoveToJoints
      name: go_observe
      params: {pose: observe}
    - behaviour: Observe
    - behaviour: NearestSurface
      params: {window: 0.2}
