# Plan a 6-DoF grasp of the object's cloud: sample grasps, keep those that score
# well near the gripper's present orientation (the thesis' filter), drop those
# whose open gripper meets the workspace cloud on its way in, and choose the
# best reachable one whose arm clears the cell; when that leaves nothing,
# sample again with twice the samples and a wider orientation interval (and,
# with shallow_hands, hands that stop short of the surface: an object lying
# flat, whose every usual hand puts the fingertips into the table).
name: sixdof_grasp
description: Sample, filter, check and choose a 6-DoF grasp, with a wider search as the fallback.
params:   # those without type and default take them from the behaviour parameters they are substituted into
  planner: {type: str, default: geometric, doc: "the grasp generator: geometric (the antipodal sampler) or learned (the VAE, weights/grasp_vae.pt)"}
  samples: {type: int, default: 300, doc: "the generator's samples: surface points the geometric sampler tries, grasps the learned one decodes (2000 is its own default); twice as many in the wider search"}
  min_score: {doc: "least grasp score the filter keeps"}
  max_angle: {doc: "most rotation from the gripper's orientation the filter keeps, degrees"}
  opening_margins: {doc: "how much wider than the grasp the fingers may open for the approach, metres, widest first (each grasp opens as wide as its check cleared)"}
  pregrasp_distance: {doc: "how far the pre-grasp backs off along the approach, metres"}
  candidates: {type: int, default: 200, doc: "best-ranked grasps the filter passes to the collision check"}
  shallow_hands: {type: float, default: 0.0, doc: "the wider search also tries hands this far short of the surface point (and half as far), metres (geometric planner; 0: none)"}
  undercut: {type: float, default: 0.0, doc: "drop the grasps whose fingertips would close where the object still widens within this far beyond them, metres (the pads above its widest part: squeezed out as it lifts; 0: none dropped)"}
  lever_weight: {doc: "the filter's rank also loses this times the lever arm of the object's weight about the closing axis, metres (0: not ranked by it)"}
  nearer_turn: {type: bool, default: false, doc: "take each grasp in the half turn about its approach nearer the hand's present orientation (the fingers are symmetric; false: as sampled)"}
ports:
  frame: {direction: in, type: RGBDFrame, doc: "the frame the clouds are from (its camera position)"}
  object_cloud: {direction: in, type: "(M, 3) float", doc: "the object's points, base frame, metres"}
  object_normals: {direction: in, type: "(M, 3) float", doc: "their unit normals"}
  workspace_cloud: {direction: in, type: "(K, 3) float", doc: "the workspace's points, base frame, metres"}
  grasps: {direction: out, type: GraspSet, doc: "the grasps that reached the choice, best first"}
  grasp: {direction: out, type: PlannedGrasp, doc: "the chosen grasp"}
root:
  selector: plan_grasp
  children:
    - sequence: first_try
      children:
        - behaviour: GenerateGrasps
          name: sample
          params: {planner: $planner, options: {samples: $samples}}
        - behaviour: FilterGrasps
          params: {min_score: $min_score, max_angle: $max_angle, top_k: $candidates, undercut: $undercut, lever_weight: $lever_weight}
        - behaviour: CloudCollisions
          params: {opening_margins: $opening_margins, pregrasp_distance: $pregrasp_distance}
        - behaviour: SelectReachable
          params: {pregrasp_distance: $pregrasp_distance, nearer_turn: $nearer_turn}
    - sequence: wider_search
      children:
        - behaviour: GenerateGrasps
          name: sample_more
          params: {planner: $planner, options: {samples: $samples, shallow: $shallow_hands}, scale: 2.0, seed: 1}
        - behaviour: FilterGrasps
          name: filter_wider
          params: {min_score: $min_score, max_angle: 90.0, top_k: $candidates, undercut: $undercut, lever_weight: $lever_weight}
        - behaviour: CloudCollisions
          name: check_wider
          params: {opening_margins: $opening_margins, pregrasp_distance: $pregrasp_distance}
        - behaviour: SelectReachable
          name: select_wider
          params: {pregrasp_distance: $pregrasp_distance, nearer_turn: $nearer_turn}
