# Plan a planar grasp of the target with GG-CNN (the thesis' first pipeline):
# when the target's mask is not inside the 300x300 window, realign the camera
# over it and detect it again (or take it from the first view if it is wholly
# in the image); GG-CNN on the object alone; drop the grasps whose open
# gripper would touch the scene seen in the frame; choose the best reachable one.
name: planar_grasp
description: Realign on the target if needed, GG-CNN grasps, the frame's collision check, the best reachable grasp.
params:   # those without type and default take them from the behaviour parameter they are substituted into
  detector: {doc: "detector weights (for the view after realigning)"}
  opening_margins: {doc: "how much wider than the grasp the fingers may open for the approach, metres, widest first"}
  pregrasp_distance: {doc: "how far the pre-grasp backs off along the approach, metres"}
  peak_distance: {type: int, default: 8, doc: "pixels between two GG-CNN grasp centres (fewer: more grasps on one object, the alternatives a pile needs)"}
ports:
  target: {direction: in, type: str, doc: "the class to grasp"}
  frame: {direction: inout, type: RGBDFrame, doc: "the frame the target's mask is from (a new one after realigning)"}
  target_mask: {direction: inout, type: "(H, W) bool", doc: "the target's pixels in that frame"}
  grasps: {direction: out, type: GraspSet, doc: "the collision-free grasps, best first"}
  grasp: {direction: out, type: PlannedGrasp, doc: "the chosen grasp"}
root:
  sequence: plan_grasp
  children:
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
      params: {planner: ggcnn, options: {top_k: 24, min_quality: 0.02, peak_distance: $peak_distance}}
    - behaviour: FilterCollisions
      params: {opening_margins: $opening_margins}
    - behaviour: SelectReachable
      params: {pregrasp_distance: $pregrasp_distance}
