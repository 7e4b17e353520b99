# clear_table.yaml's loop with the planar pipeline (the thesis' first): each
# grasp from GG-CNN on the chosen object's mask, realigning the camera over it
# when it is outside GG-CNN's window, the frame's collision check, the
# reachable ones.  The same parameters, the same end rule.
#   bt-grasp run clear_table_planar --scene tabletop
#   bt-grasp bench --protocol clutter --tree clear_table_planar --placement pile --objects-per-round 5 --rounds 100 --out out/clutter_pile_planar
name: clear_table_planar
description: Clear the table one object at a time (GG-CNN grasps), until it is clear or two picks in a row fail.
scene: tabletop
params:   # those without type and default take them from the behaviour or subtree parameter they are substituted into
  detector: {type: str, default: ../weights/detector_clutter.pt, doc: "detector weights (default: the one fine-tuned on piles and packed scenes, weights/detector_clutter.pt.md)"}
  order: {doc: "which object first: topmost (highest point), graspable (best GG-CNN score) or listed (the order of 'classes')"}
  classes: {doc: "selective clearing: only these classes, in this order (with order=listed); []: every object"}
  workspace: {doc: "[x_min, y_min, x_max, y_max] of the table to clear, base frame, metres; []: all but the bins"}
  max_failures: {doc: "failed picks in a row that end the round (the protocol's 2)"}
  opening_margins: {doc: "how much wider than the grasp the fingers may open for the approach, metres, widest first"}
  pick_timeout: {type: float, default: 40.0, doc: "simulated seconds one pick may take"}
root:
  sequence: clear
  children:
    - repeat_until: picks
      key: table_clear
      value: true
      max_failures: $max_failures
      give_up_on: [gripper_fault]   # a protective stop is a failed pick: the next one unlocks it first
      child:
        sequence: one_pick
        children:
          - subtree: subtrees/recover_stop.yaml
            name: recover
          - timeout: pick_time
            seconds: $pick_timeout
            child:
              parallel: watched_pick   # the arm is watched at every tick, while the pick looks, plans or moves
              policy: selected
              selected: [pick_one]
              children:
                - sequence: pick_one
                  children:
                    - subtree: subtrees/clutter_look.yaml
                      name: look
                      params: {detector: $detector}
                    - selector: clear_or_take
                      children:
                        - behaviour: TableClear
                          params: {classes: $classes, workspace: $workspace}
                        - sequence: take_next
                          children:
                            - behaviour: ChooseNext
                              params: {order: $order, classes: $classes, workspace: $workspace}
                            - subtree: subtrees/planar_grasp.yaml
                              name: plan
                              params: {detector: $detector, opening_margins: $opening_margins, pregrasp_distance: 0.12,
                                       peak_distance: 3}   # several grasps per object: in a pile the best often meets a neighbour
                            - subtree: subtrees/grasp_and_bin.yaml
                              name: take
                            - subtree: subtrees/release.yaml
                              name: drop
                - behaviour: WatchArm
                  name: watch_arm
    - behaviour: MoveToJoints
      name: back_to_observe
      params: {pose: observe}
