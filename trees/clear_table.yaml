# Clear the table of a pile, one object at a time, as VGN's clutter-removal
# protocol counts it (Breyer et al., CoRL 2020): look, take the next object to
# its class' bin, look again (the pile has moved), until nothing is left on the
# table or two picks in a row have failed.  The 6-DoF pipeline plans each grasp:
# the chosen object's cloud, sampled grasps, the thesis' filter, the workspace
# cloud's collision check (the neighbours included), the reachable ones.
#   bt-grasp run clear_table --scene tabletop
#   bt-grasp run clear_table --param order=graspable            # the best GG-CNN score first
#   bt-grasp run clear_table --param 'classes=[vase, nozzle]'   # selective: these classes, in this order
#   bt-grasp bench --protocol clutter --placement pile --objects-per-round 5 --rounds 100 --out out/clutter_pile
# The planar (GG-CNN) pipeline in the same loop: clear_table_planar.yaml.
# A gripper fault ends the round at once; a protective stop (a finger met
# something hidden in the pile) fails the pick, and the next pick first unlocks
# the arm and backs the hand out along its approach (subtrees/recover_stop.yaml).
name: clear_table
description: Clear the table one object at a time (6-DoF grasps), until it is clear or two picks in a row fail.
scene: tabletop
params:   # those without type and default take them from the behaviour or subtree parameter they are substituted into
  detector: {type: str, default: ../weights/detector_clutter.pt, doc: "detector weights (default: the one fine-tuned on piles and packed scenes, weights/detector_clutter.pt.md)"}
  order: {doc: "which object first: topmost (highest point), graspable (best GG-CNN score) or listed (the order of 'classes')"}
  classes: {doc: "selective clearing: only these classes, in this order (with order=listed); []: every object"}
  workspace: {doc: "[x_min, y_min, x_max, y_max] of the table to clear, base frame, metres; []: all but the bins"}
  max_failures: {doc: "failed picks in a row that end the round (the protocol's 2)"}
  samples: {doc: "surface points the sampler tries"}
  min_score: {doc: "least grasp score the filter keeps"}
  max_angle: {doc: "most rotation from the gripper's orientation the filter keeps, degrees"}
  opening_margins: {doc: "how much wider than the grasp the fingers may open for the approach, metres, widest first"}
  undercut: {type: float, default: 0.0, doc: "drop the grasps whose fingertips close where the object still widens within this far beyond them, metres (0: none dropped; 0.02 measured worse on 40 pile rounds, docs/bench/clutter_pile_6dof.md)"}
  lever_weight: {type: float, default: 5.0, doc: "rank the grasps also by the lever arm of the object's weight about the closing axis: this much score per metre (0: not ranked by it; 5 measured better on 100 pile rounds, docs/bench/clutter_pile_6dof.md)"}
  unexplained: {type: bool, default: true, doc: "take what stands on the table where no detection is too, as class unknown, after every detected object, to the bin nearest the hand (false: the table is clear when the detector sees nothing on it)"}
  pick_timeout: {type: float, default: 60.0, doc: "simulated seconds one pick may take"}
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
                      params: {detector: $detector, unexplained: $unexplained}
                    - selector: clear_or_take
                      children:
                        - behaviour: TableClear
                          params: {classes: $classes, workspace: $workspace}
                        - sequence: take_next
                          children:
                            - behaviour: ChooseNext
                              params: {order: $order, classes: $classes, workspace: $workspace}
                            - behaviour: ObjectCloud
                            - behaviour: WorkspaceCloud
                            - subtree: subtrees/sixdof_grasp.yaml
                              name: plan
                              params: {samples: $samples, min_score: $min_score, max_angle: $max_angle, opening_margins: $opening_margins,
                                       pregrasp_distance: 0.12, candidates: 1000,   # in a pile most of the best-ranked 200 meet a neighbour
                                       shallow_hands: 0.02,   # flat parts: the usual hands' fingertips reach the table
                                       undercut: $undercut, lever_weight: $lever_weight}
                            - subtree: subtrees/grasp_and_bin.yaml
                              name: take
                              params: {unbinned: nearest}   # an unknown object: what counts is that it left the table
                            - subtree: subtrees/release.yaml
                              name: drop
                - behaviour: WatchArm
                  name: watch_arm
    - behaviour: MoveToJoints
      name: back_to_observe
      params: {pose: observe}
