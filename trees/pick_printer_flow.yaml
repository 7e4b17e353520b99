# Selective 6-DoF pick inside the 3D printer, flowing: pick_printer.yaml's
# pipeline, each grasp taken in the half turn nearer the hand, with the execution
# of subtrees/printer_take_out_flow.yaml (the gripper acts while the arm moves,
# a joint swing to the bin where its check allows, the release as the arm arrives).
#   bt-grasp bench --compare trees/pick_printer.yaml trees/pick_printer_flow.yaml --scene printer --out out/flow_printer
# What pick_printer.yaml does:
# detect the requested class, back-project its mask into a cloud and clean it,
# sample many 6-DoF grasps on it, keep those that score well near the gripper's
# present orientation, drop those whose open gripper (at the grasp or on its way
# in) meets the workspace cloud, keep the reachable ones whose arm clears the
# printer, approach through the open front, lift off the bed, back out of the
# printer, and drop the object in the bin.
#   bt-grasp run trees/pick_printer.yaml --target vase
# Recoveries: a detection miss or a bad frame is looked at again; the next grasp
# when one is unreachable or its arm would hit the printer (SelectReachable walks
# the ranked list); when the filter or the checks leave nothing, sampling again
# with twice the samples and a wider orientation interval; a new observation
# when the grasp closes on nothing or the object slips; a stage that does not
# finish is timed out and retried.  A protective stop or a gripper fault ends
# the run at once, where it stands.
name: pick_printer_flow
description: Selective 6-DoF pick in the printer, the gripper acting while the arm moves and fewer stops on the way to the bin.
scene: printer
params:   # those without type and default take them from the subtree or behaviour parameter they are substituted into
  detector: {doc: "detector weights"}
  attempts: {type: int, default: 3, doc: "picks of the object tried before giving up"}
  planner: {doc: "the grasp generator: geometric (antipodal) or learned (VAE; give it samples=2000)"}
  samples: {doc: "the generator's samples: surface points the geometric sampler tries, grasps the learned one decodes"}
  min_score: {doc: "least grasp score the filter keeps (0.5: no seen contact contradicts the grasp)"}
  max_angle: {doc: "most rotation from the gripper's orientation the filter keeps, degrees"}
  candidates: {doc: "best-ranked grasps checked for collisions"}
  opening_margins: {doc: "how much wider than the grasp the fingers may open for the approach, metres, widest first (each grasp opens as wide as its check cleared)"}
  attempt_timeout: {type: float, default: 60.0, doc: "simulated seconds one attempt may take"}
  decisions: {doc: "folder for the pictures of each decision"}
  front_x: {type: float, default: 0.47, doc: "TCP x at which the hand and a held object are out of the printer's front (its posts stand at x = 0.55), metres"}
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
                  params: {detector: $detector, front_x: $front_x}
                - subtree: subtrees/sixdof_grasp.yaml
                  name: plan
                  params: {planner: $planner, samples: $samples, min_score: $min_score, max_angle: $max_angle, opening_margins: $opening_margins,
                           pregrasp_distance: 0.15, candidates: $candidates, nearer_turn: true}
                - behaviour: SaveGraspPicture
                  params: {out: $decisions}
                - subtree: subtrees/printer_take_out_flow.yaml
                  name: take_out
                  params: {front_x: $front_x}
            - behaviour: WatchArm
              name: watch_arm
