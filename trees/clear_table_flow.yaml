# Clear the table of a pile as clear_table.yaml does (VGN's clutter-removal protocol: until nothing is left on the
# table or two picks in a row have failed; the same 6-DoF planning), with the next pick decided while the arm carries
# the current object:
#   - the grasp closes and the hold is verified; the object goes straight up (lift) and on, without a stop, to the
#     observation pose, where the camera looks with the arm still and the object in the hand (its box from VerifyHold
#     and the fingers masked out of the depth: Observe mask_held);
#   - the carry to the object's bin (the hand at rest over it, the fingers letting go as it arrives) runs beside the
#     decision on that frame: the detections, the table clear or the next object, its clouds and its 6-DoF grasp;
#   - from the bin the arm goes straight into the next pick's pre-grasp and approach (the grasp's joints chosen again
#     from where the arm is, over the bin), never back to the observation pose; only when the decision beside the carry
#     found nothing does the next pick go to the observation pose and look with an empty hand, as clear_table.yaml does.
#   bt-grasp run clear_table_flow --scene pile
#   bt-grasp bench --protocol clutter --placement pile --objects-per-round 5 --rounds 10 --tree trees/clear_table_flow.yaml --out out/ov_flow
# A protective stop or a gripper fault ends the round at once.
name: clear_table_flow
description: Clear the table one object at a time (6-DoF grasps), deciding the next pick while the arm carries the current one.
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
  undercut: {doc: "drop the grasps whose fingertips close where the object still widens within this far beyond them, metres (0, as clear_table.yaml: 0.02 measured worse there)"}
  pick_timeout: {type: float, default: 60.0, doc: "simulated seconds one pick may take (the carry of the one before and the decision included)"}
  close_speed: {type: float, default: 0.25, minimum: 0.03, maximum: 0.25, doc: "finger speed of the close, m/s (the 2F-140's full speed)"}
  close_ahead: {type: float, default: 0.2, minimum: 0.0, maximum: 0.5, doc: "how long before the arm is due at the grasp the fingers may start closing, seconds (0: as it arrives)"}
  lift: {type: float, default: 0.2, minimum: 0.0, doc: "how far above the grasp the object rises straight up before the motion turns to the observation pose, metres"}
  drop_height: {type: float, default: 0.05, minimum: 0.0, doc: "height of the release point above the bin's drop pose, metres"}
blackboard:
  held_object: null   # nothing in the hand at the start
root:
  sequence: clear
  children:
    - repeat_until: picks
      key: table_clear
      value: true
      max_failures: $max_failures
      give_up_on: [protective_stop, gripper_fault]
      child:
        timeout: pick_time
        seconds: $pick_timeout
        child:
          parallel: watched_pick   # the arm is watched at every tick, while the pick looks, plans or moves
          policy: selected
          selected: [pick_one]
          children:
            - sequence: pick_one
              children:
                - behaviour: WriteBlackboard
                  name: no_plan_yet
                  params: {key: planned, value: false}
                - selector: to_the_look
                  children:
                    - guard: go_look   # an empty hand (the first pick, or after a failed one): to the observation pose
                      key: held_object
                      value: null
                      child:
                        sequence: to_observe
                        children:
                          - behaviour: WriteBlackboard
                            name: empty_hand
                            params: {key: carrying, value: false}
                          - behaviour: MoveToJoints
                            name: go_observe
                            params: {pose: observe}
                    - sequence: lift_to_look   # the object the last pick took: straight up and on to the observation pose
                      children:               # (last: a lift refused is the pick's failure, with its code)
                        - behaviour: WriteBlackboard
                          name: carrying
                          params: {key: carrying, value: true}
                        - behaviour: MoveToJoints
                          name: lift_to_look
                          params: {pose: observe, lift: $lift}
                - behaviour: Observe   # the arm still; the object in the hand and the fingers masked out
                  name: look
                  params: {mask_held: true}
                - selector: still_scene
                  children:
                    - behaviour: CheckBlackboard   # the object just lifted out: the carry to the observation pose gave the pile a second
                      name: after_a_lift
                      params: {key: carrying, value: true}
                    - behaviour: AwaitStill   # an empty hand, after a failed pick: what it dropped may still roll (as clutter_look.yaml)
                - parallel: carry_and_decide
                  children:
                    - selector: deliver
                      children:
                        - behaviour: CheckBlackboard
                          name: nothing_to_carry
                          params: {key: carrying, value: false}
                        - sequence: carry   # to the bin, at rest over it, letting go as the hand arrives
                          children:
                            - parallel: carry_and_drop
                              children:
                                - behaviour: MoveToBin
                                  name: to_bin
                                  params: {height: $drop_height, turn: true}
                                - behaviour: ReleaseOverBin
                                  params: {height: $drop_height}
                            - behaviour: AwaitGripper
                              name: let_go
                    - selector: decide
                      children:
                        - sequence: decide_next
                          children:
                            - behaviour: SucceedAfter   # one tick: the decision starts with the carry under way (on the
                              name: carry_under_way     # simulated clock it runs inside its tick, beside the motion only
                              params: {ticks: 1}        # when that started in an earlier tick; a real cell loses 40 ms)
                            - behaviour: DetectObjects   # what lies mostly where the hand was masked out is not placed
                              params: {weights: $detector, max_no_depth: 0.5}
                            - subtree: subtrees/plan_pick_overlap.yaml
                              name: next_pick
                              params: {order: $order, classes: $classes, workspace: $workspace, samples: $samples,
                                       min_score: $min_score, max_angle: $max_angle, opening_margins: $opening_margins,
                                       undercut: $undercut}
                              remap: {target: next_target, grasps: next_grasps, grasp: next_grasp}
                            - behaviour: WriteBlackboard
                              name: decided
                              params: {key: planned, value: true}
                        - behaviour: CheckBlackboard   # the decision beside the carry found nothing (the object in the hand
                          name: look_again_empty       # may have hidden one): the next pick looks with an empty hand
                          params: {key: carrying, value: true}
                - selector: clear_or_take
                  children:
                    - behaviour: CheckBlackboard
                      name: seen_clear
                      params: {key: table_clear, value: true}
                    - sequence: delivered   # delivered, nothing decided: the next pick looks from the observation pose
                      children:
                        - behaviour: CheckBlackboard
                          name: carried
                          params: {key: carrying, value: true}
                        - behaviour: CheckBlackboard
                          name: nothing_decided
                          params: {key: planned, value: false}
                    - sequence: take   # last: a failed take is the pick's failure, with its own error code
                      children:
                        - behaviour: CheckBlackboard
                          name: has_plan
                          params: {key: planned, value: true}
                        - behaviour: CopyBlackboard
                          name: take_next
                          params: {source: next_target, target: target}
                        - behaviour: SelectReachable   # the decision's grasps, their joints from where the arm is now (over the bin)
                          name: reach_from_here
                          params: {grasps: next_grasps, pregrasp_distance: 0.12}
                        - behaviour: Grip   # the fingers to the grasp's opening before the arm leaves: the approach is checked
                          name: open_for_grasp  # as wide as they are, and after a release or at the first pick they are wider
                          params: {action: pre_grasp, speed: 0.25}   # no contact: the 2F-140's full speed
                        - parallel: approach_and_close
                          children:
                            - behaviour: ApproachGrasp   # from the bin into the pre-grasp and on along the straight approach without stopping
                              params: {tight: true, via_pregrasp: true}
                            - behaviour: Grip
                              name: close
                              params: {action: close, force: 40.0, speed: $close_speed, at_arrival: true, ahead: $close_ahead}
                        - behaviour: VerifyHold   # the object in the hand: the lift's and the carry's checks take its box
            - behaviour: WatchArm
              name: watch_arm
    - behaviour: MoveToJoints
      name: back_to_observe
      params: {pose: observe}
