# Selective planar grasping on the table (the thesis' first pipeline, made better):
# detect the requested class, realign the camera over it when it is not in the
# GG-CNN window, generate grasps with GG-CNN on the object alone, drop those
# whose open gripper would touch the scene, keep the reachable ones, pick, and
# drop the object in its class' bin.
#   bt-grasp run trees/pick_tabletop.yaml --scene tabletop --target vase
name: pick_tabletop
description: Selective planar pick with a detector and GG-CNN; realignment, retries and fallbacks.
params:
  detector: {type: str, default: weights/detector.pt, doc: "detector weights"}
  ggcnn: {type: str, default: weights/ggcnn.pt, doc: "GG-CNN weights"}
  decisions: {type: str, default: out/decisions, doc: "folder for the annotated images of each decision"}
blackboard:
  target: vase
root:
  sequence: pick
  children:
    - retry: attempts
      attempts: 3
      child:
        sequence: attempt
        children:
          - retry: find_target
            attempts: 2
            child:
              sequence: look
              children:
                - behaviour: MoveToJoints
                  name: go_observe
                  params: {pose: observe}
                - behaviour: Observe
                - behaviour: Detect
                  params: {weights: $detector}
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
          - behaviour: PlanarGrasps
            params: {weights: $ggcnn, top_k: 12}
          - behaviour: FilterCollisions
          - behaviour: SelectReachable
            params: {pregrasp_distance: 0.12}
          - behaviour: SaveDecision
            params: {out: $decisions}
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
