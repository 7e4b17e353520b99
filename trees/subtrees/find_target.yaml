# To the observation pose, a frame, and the requested class in it: its mask and
# every detection of the frame.  A detection miss or a bad frame is looked at
# again once.
name: find_target
description: Observe the table and detect the requested class.
params:
  detector: {}   # Detect's weights
ports:
  target: {direction: in, type: str, doc: "the requested class"}
  frame: {direction: out, type: RGBDFrame, doc: "the frame the target was found in"}
  target_mask: {direction: out, type: "(H, W) bool", doc: "the target's pixels"}
  detections: {direction: out, type: "list[Detection]", doc: "every detection of the frame"}
root:
  retry: find_target
  attempts: 2
  child:
    sequence: look
    children:
      - behaviour: MoveToJoints
        name: go_observe
        params: {pose: observe}
      - behaviour: Observe
      - behaviour: Detect
        params: {weights: $detector}
