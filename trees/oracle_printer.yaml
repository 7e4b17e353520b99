# Take the target out of the 3D printer through its open side, with grasps read
# from the simulator's ground truth. Success (judged by the bench) is the object
# leaving the printer held by the gripper.
#   bt-grasp run trees/oracle_printer.yaml --scene printer --set target=vase
name: oracle_printer
description: Oracle side pick inside the printer (ground-truth grasps), retreat out of the printer.
scene: printer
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
            params: {planner: oracle, options: {style: side}}
          - behaviour: SelectReachable
            params: {pregrasp_distance: 0.22}
          - behaviour: Grip
            name: open_for_grasp
            params: {action: pre_grasp}
          - behaviour: MoveToPregrasp
          - behaviour: ApproachGrasp
          - behaviour: Grip
            name: close
            params: {action: close, force: 40.0}
          - behaviour: Retreat
            name: lift_off_bed
            params: {dz: 0.04}
          - behaviour: Retreat
            name: out_of_printer
            params: {dx: -0.28, dz: 0.04}
          - behaviour: VerifyHold
