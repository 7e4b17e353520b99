# The 6-DoF pipeline on the table, flowing: pick_tabletop_6dof.yaml's pipeline,
# each grasp taken in the half turn nearer the hand, with the execution of
# subtrees/grasp_and_bin_flow.yaml (the gripper acts while the arm moves; the
# carry goes through the bin back to the observation pose in one blended motion).
#   bt-grasp bench --compare trees/pick_tabletop_6dof.yaml trees/pick_tabletop_6dof_flow.yaml --scene tabletop --out out/flow_6dof
# What pick_tabletop_6dof.yaml does:
# The 6-DoF pipeline on the table (the thesis' Section 4.10: its second
# pipeline in the first pipeline's scene), to compare with pick_tabletop.yaml
# on the same seeds: detect the requested class, back-project its mask into a
# cloud and clean it, sample many 6-DoF grasps on it, keep those that score well
# near the gripper's present orientation, drop those whose open gripper meets
# the workspace cloud (the table and the neighbours), keep the reachable ones,
# pick, and carry the object to its class' bin.
#   bt-grasp bench --compare trees/pick_tabletop.yaml trees/pick_tabletop_6dof.yaml --scene tabletop --out out/table_compare
# Recoveries as in pick_printer.yaml: a detection miss is looked at again; the
# next grasp when one is unreachable; sampling again with twice the samples and
# a wider orientation interval when the filter or the checks leave nothing; a
# new observation when the grasp closes on nothing or the object slips.
name: pick_tabletop_6dof_flow
description: Selective 6-DoF pick on the table, the gripper acting while the arm moves and no stop between the bin and the next look.
scene: tabletop
params:   # those without type and default take them from the subtree or behaviour parameter they are substituted into
  detector: {doc: "detector weights"}
  attempts: {type: int, default: 3, doc: "picks of the object tried before giving up"}
  samples: {doc: "surface points the sampler tries"}
  min_score: {doc: "least grasp score the filter keeps"}
  max_angle: {doc: "most rotation from the gripper's orientation the filter keeps, degrees"}
  opening_margins: {doc: "how much wider than the grasp the fingers may open for the approach, metres, widest first (each grasp opens as wide as its check cleared)"}
  attempt_timeout: {type: float, default: 60.0, doc: "simulated seconds one attempt may take (the objects moved off the target included)"}
  max_moved: {type: int, default: 3, minimum: 1, doc: "most objects taken off the target, each to its own class' bin, before it is picked"}
  decisions: {doc: "folder for the pictures of each decision"}
  close_speed: {doc: "finger speed of the close, m/s"}
  lift: {doc: "how far the lift rises straight up from the grasp, metres"}
blackboard:
  target: vase
root:
  sequence: pick
  children:
    - retry: attempts
      attempts: $attempts
      give_up_on: [protective_stop, gripper_fault]
      child:
        timeout: attempt_time
        seconds: $attempt_timeout
        child:
          parallel: watched_attempt   # the arm is watched at every tick, while the attempt looks, plans or moves
          policy: selected
          selected: [attempt]
          children:
            - sequence: attempt
              children:
                - subtree: subtrees/printer_look.yaml
                  name: look
                  params: {detector: $detector, front_x: -10.0}   # no printer front to stop at on the table
                - selector: free_or_uncover   # the target taken out of a pile: what lies on it goes to its own bin first
                  children:
                    - behaviour: TargetFree
                    - retry: uncover
                      attempts: $max_moved
                      give_up_on: [protective_stop, gripper_fault, detection_miss]   # the coverer is picked once; failed, the attempt looks again
                      child:
                        sequence: uncover_one
                        children:
                          - behaviour: PickCoverer
                          - behaviour: ObjectCloud
                            name: coverer_cloud
                            params: {mask: pick_mask}
                          - subtree: subtrees/sixdof_grasp.yaml
                            name: plan_coverer
                            params: {samples: $samples, min_score: $min_score, max_angle: $max_angle, opening_margins: $opening_margins,
                                     pregrasp_distance: 0.12}
                          - subtree: subtrees/grasp_and_bin_flow.yaml   # it ends at the observation pose, the coverer dropped
                            name: take_coverer
                            params: {close_speed: $close_speed, lift: $lift}
                            remap: {target: pick_class}
                          - subtree: subtrees/printer_look.yaml
                            name: look_again
                            params: {detector: $detector, front_x: -10.0}
                          - behaviour: TargetFree
                            name: free_now
                - subtree: subtrees/sixdof_grasp.yaml
                  name: plan
                  params: {samples: $samples, min_score: $min_score, max_angle: $max_angle, opening_margins: $opening_margins,
                           pregrasp_distance: 0.12, nearer_turn: true}
                - behaviour: SaveGraspPicture
                  params: {out: $decisions}
                - subtree: subtrees/grasp_and_bin_flow.yaml
                  name: take
                  params: {close_speed: $close_speed, lift: $lift}
            - behaviour: WatchArm
              name: watch_arm
