# The clearing tree's decision for the next pick, on the latest frame and its detections: the object to take next, its
# clouds and its 6-DoF grasp (sixdof_grasp.yaml), or, when that finds nothing, whether the table is clear.  A frame
# taken with an object in the hand (masked out of it) hides part of the table behind the hand: the workspace cloud
# takes that space as occupied, so that no grasp goes into what the hand hid.  The flowing clearing tree
# (clear_table_flow.yaml) runs it while the arm carries the object just taken, on the frame the camera took above the
# table with that object in the hand (masked out), and at the observation pose when it holds nothing.
name: plan_pick_overlap
description: The table clear, or the next object and its 6-DoF grasp, on the latest frame.
params:   # those without type and default take them from the behaviour or subtree parameter they are substituted into
  order: {doc: "which object first: topmost (highest point), graspable (best GG-CNN score) or listed (the order of 'classes')"}
  classes: {doc: "selective clearing: only these classes, in this order (with order=listed); []: every object"}
  workspace: {doc: "[x_min, y_min, x_max, y_max] of the table to clear, base frame, metres; []: all but the bins"}
  samples: {doc: "surface points the sampler tries"}
  min_score: {doc: "least grasp score the filter keeps"}
  max_angle: {doc: "most rotation from the gripper's orientation the filter keeps, degrees"}
  opening_margins: {doc: "how much wider than the grasp the fingers may open for the approach, metres, widest first"}
  undercut: {doc: "drop the grasps whose fingertips close where the object still widens within this far beyond them, metres (0: none dropped)"}
ports:
  frame: {direction: in, type: RGBDFrame, doc: "the frame the objects were found in"}
  held_object: {direction: in, type: HeldObject, doc: "the object in the hand when the frame was taken (None: an empty hand)"}
  detections: {direction: in, type: "list[Detection]", doc: "every detection of the frame"}
  table_clear: {direction: out, type: bool, doc: "true when the frame shows the table clear, false while objects are left"}
  target: {direction: out, type: str, doc: "the next object's class (its bin)"}
  grasps: {direction: out, type: GraspSet, doc: "the grasps that reached the choice, best first"}
  grasp: {direction: out, type: PlannedGrasp, doc: "the chosen grasp, its joints chosen from the arm's joints at the decision"}
root:
  selector: plan_or_clear
  children:
    - sequence: plan_next
      children:
        - behaviour: ChooseNext   # nothing left to take: detection_miss, and the table is seen clear below
          params: {order: $order, classes: $classes, workspace: $workspace}
        - behaviour: ObjectCloud
        - behaviour: WorkspaceCloud   # with an object in the hand, what it hides counts as occupied
          params: {unseen_held: true}
        - subtree: sixdof_grasp.yaml
          name: plan
          params: {samples: $samples, min_score: $min_score, max_angle: $max_angle, opening_margins: $opening_margins,
                   pregrasp_distance: 0.12, candidates: 1000,   # in a pile most of the best-ranked 200 meet a neighbour
                   shallow_hands: 0.02,   # flat parts: the usual hands' fingertips reach the table
                   undercut: $undercut}
    - behaviour: TableClear   # after a plan that found nothing: whether anything is left at all
      params: {classes: $classes, workspace: $workspace}
