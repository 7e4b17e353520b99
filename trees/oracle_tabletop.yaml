# Pick the target from the table with grasps read from the simulator's ground truth,
# and drop it in its class' bin. It benchmarks the cell (arm, gripper, motion,
# physics), not perception: the learned pipelines are measured against it.
#   bt-grasp run trees/oracle_tabletop.yaml --scene tabletop --set target=vase
name: oracle_tabletop
description: Oracle pick on the table (ground-truth grasps), drop in the bin.
scene: tabletop
blackboard:
  target: vase
root:
  sequence: pick
  children:
    - behaviour: MoveToJoints
      name: go_observe
      params: {pose: observe}
    - behaviour: Observe
    - retry: attempts
      attempts: 2
      child:
        sequence: grasp_object
        children:
          - behaviour: GenerateGrasps
            params: {planner: oracle, options: {style: top}}
          - behaviour: SelectReachable
            params: {pregrasp_distance: 0.12}
          - behaviour: Grip
            name: open_for_grasp
            params: {action: pre_grasp}
          - behaviour: MoveToPregrasp
          - behaviour: ApproachGrasp
          - behaviour: Grip
            name: close
            params: {action: close, force: 40.0}
          - behaviour: Retreat
            name: lift
            params: {dz: 0.2}
          - behaviour: VerifyHold
    - behaviour: MoveToBin
    - behaviour: Grip
      name: release
      params: {action: open}
    - behaviour: MoveToJoints
      name: back_to_observe
      params: {pose: observe}
