# The thesis' ablation in the printer (its Section 4.9): stages 1 to 14, the full pipeline in one attempt.
# One attempt, no recovery, so that the three trees differ only in their stages:
#   printer_stages_1_6.yaml   the highest-score reachable grasp, no filter, no collision check
#   printer_stages_1_10.yaml  the thesis' filter, no collision check
#   printer_stages_1_14.yaml  the full pipeline (filter, cloud check, the arm's approach check)
# Without the checks a grasp whose arm or gripper would hit the printer is still chosen; the
# safety check of every motion then refuses it (in the thesis' runs the gripper hit the printer).
#   bt-grasp bench --compare trees/ablation/printer_stages_1_6.yaml trees/ablation/printer_stages_1_10.yaml \
#     trees/ablation/printer_stages_1_14.yaml --scene printer --trials-per-object 20 --out out/ablation
name: printer_stages_1_14
description: "6-DoF pick in the printer, ablation: stages 1 to 14, the full pipeline in one attempt."
scene: printer
params:
  front_x: {type: float, default: 0.47, doc: "TCP x at which the hand and a held object are out of the printer's front (its posts stand at x = 0.55), metres"}
blackboard:
  target: vase
root:
  sequence: pick
  children:
    - sequence: attempt
      children:
        - subtree: ../subtrees/printer_look.yaml
          name: look
          params: {front_x: $front_x}
        - sequence: plan_grasp
          children:
            - behaviour: GenerateGrasps
              params: {planner: geometric}
            - behaviour: FilterGrasps
              params: {min_score: 0.5, max_angle: 60.0}
            - behaviour: CloudCollisions
              params: {pregrasp_distance: 0.15}
            - behaviour: SelectReachable
              params: {pregrasp_distance: 0.15}
        - subtree: ../subtrees/printer_take_out.yaml
          name: take_out
          params: {front_x: $front_x}
    - subtree: ../subtrees/release.yaml
      name: finish
