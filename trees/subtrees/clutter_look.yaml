# To the observation pose, a frame of a still scene (looks a moment apart until
# they agree: an object a failed pick dropped may still roll), and every object
# the detector finds in it (no class requested: the clearing tree chooses among
# them; with unexplained, also what stands on the table that no detection
# covers, as class unknown).  A bad frame is looked at again once.
name: clutter_look
description: Observe the table and detect every object on it.
params:
  detector: {}   # DetectObjects' weights
  unexplained: {doc: "also report what stands on the table where no detection is, as class unknown"}
ports:
  frame: {direction: out, type: RGBDFrame, doc: "the frame the objects were found in"}
  detections: {direction: out, type: "list[Detection]", doc: "every detection of the frame (possibly none)"}
root:
  retry: find_objects
  attempts: 2
  child:
    sequence: look
    children:
      - behaviour: MoveToJoints
        name: go_observe
        params: {pose: observe}
      - behaviour: Observe
      - behaviour: AwaitStill
      - behaviour: DetectObjects
        params: {weights: $detector, unexplained: $unexplained}
