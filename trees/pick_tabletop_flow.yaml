# Selective planar pick on the table, flowing: pick_tabletop.yaml's pipeline
# with the execution of subtrees/grasp_and_bin_flow.yaml (the gripper acts while
# the arm moves; the carry goes through the bin back to the observation pose in
# one blended motion, letting go on the way).  Compare it with today's tree:
#   bt-grasp bench --compare trees/pick_tabletop.yaml trees/pick_tabletop_flow.yaml --scene tabletop --out out/flow
# What pick_tabletop.yaml does:
# detect the requested class, realign the camera over it when it is not in the
# GG-CNN window, generate grasps with GG-CNN on the object alone, drop those
# whose open gripper would touch the scene, keep the reachable ones, pick, carry
# the object to its class' bin watching that it stays in the fingers, and drop it.
#   bt-grasp run trees/pick_tabletop.yaml --scene tabletop --target vase
# Recoveries: a detection miss or a bad frame is looked at again; a target
# outside the window is realigned on (or, when no view over it is in reach,
# taken from the first view if it is wholly in the image); the next grasp when one is unreachable or
# in collision (SelectReachable walks the ranked list); a new observation when
# all fail, when the grasp closes on nothing, or when the object slips on the
# way to the bin; a stage that does not finish is timed out and retried.  A
# protective stop or a gripper fault ends the run at once, where it stands.
name: pick_tabletop_flow
description: Selective planar pick with a detector and GG-CNN, the gripper acting while the arm moves and no stop between the bin and the next look.
scene: tabletop
params:   # those without type and default take them from the behaviour parameter they are substituted into
  detector: {doc: "detector weights"}
  ggcnn: {type: str, default: ../weights/ggcnn.pt, doc: "GG-CNN weights (relative to this file)"}
  decisions: {doc: "folder for the annotated images of each decision"}
  attempts: {type: int, default: 3, doc: "picks of the object tried before giving up"}
  opening_margins: {doc: "how much wider than the grasp the fingers may open for the approach, metres, widest first (each grasp opens as wide as its check cleared)"}
  attempt_timeout: {type: float, default: 40.0, doc: "simulated seconds one attempt may take (the objects moved off the target included)"}
  max_moved: {type: int, default: 3, minimum: 1, doc: "most objects taken off the target, each to its own class' bin, before it is picked"}
  close_speed: {doc: "finger speed of the close, m/s"}
  close_ahead: {doc: "how long before the arm is due at the grasp the fingers may start closing, seconds"}
  pregrasp_distance: {type: float, default: 0.12, minimum: 0.0, doc: "how far the pre-grasp backs off along the approach (the approach checked for collisions and then followed in a straight line), metres"}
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
                - subtree: subtrees/find_target.yaml
                  name: look
                  params: {detector: $detector}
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
                          - subtree: subtrees/planar_grasp.yaml
                            name: plan_coverer
                            params: {detector: $detector, opening_margins: $opening_margins, pregrasp_distance: 0.12}
                            remap: {target: pick_class, target_mask: pick_mask}
                          - subtree: subtrees/grasp_and_bin_flow.yaml   # it ends at the observation pose, the coverer dropped
                            name: take_coverer
                            params: {close_speed: $close_speed, close_ahead: $close_ahead, lift: $lift}
                            remap: {target: pick_class}
                          - subtree: subtrees/find_target.yaml
                            name: look_again
                            params: {detector: $detector}
                          - behaviour: TargetFree
                            name: free_now
                - selector: window
                  children:
                    - behaviour: InWindow
                    - sequence: realign
                      children:
                        - behaviour: Realign
                        - behaviour: Observe
                          name: observe_again
                        - behaviour: Detect
                          name: detect_again
                          params: {weights: $detector}
                    - behaviour: InWindow
                      name: whole_in_view
                      params: {margin: 2}
                - behaviour: GenerateGrasps
                  name: ggcnn
                  params: {planner: ggcnn, options: {weights: $ggcnn, top_k: 24, min_quality: 0.02}}
                - behaviour: FilterCollisions
                  params: {opening_margins: $opening_margins, pregrasp_distance: $pregrasp_distance}
                - behaviour: SelectReachable
                  params: {pregrasp_distance: $pregrasp_distance, nearer_turn: true}
                - behaviour: SaveDecision
                  params: {out: $decisions}
                - subtree: subtrees/grasp_and_bin_flow.yaml
                  name: take
                  params: {close_speed: $close_speed, close_ahead: $close_ahead, lift: $lift}
            - behaviour: WatchArm
              name: watch_arm
