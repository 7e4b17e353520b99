# Plan a 6-DoF grasp of the object's cloud: sample grasps, keep those that score
# well near the gripper's present orientation (the thesis' filter), drop those
# whose open gripper meets the workspace cloud on its way in, and choose the
# best reachable one whose arm clears the cell; when that leaves nothing,
# sample again with twice the samples and a wider orientation interval.
name: sixdof_grasp
description: Sample, filter, check and choose a 6-DoF grasp, with a wider search as the fallback.
params:
  samples: {type: int, default: 300, doc: "surface points the sampler tries"}
  min_score: {type: float, default: 0.5, doc: "least grasp score the filter keeps"}
  max_angle: {type: float, default: 60.0, doc: "most rotation from the gripper's orientation the filter keeps, degrees"}
  opening_margin: {type: float, default: 0.02, doc: "how much wider than the grasp the fingers open for the approach (and are checked), metres"}
  pregrasp_distance: {type: float, default: 0.12, doc: "how far the pre-grasp backs off along the approach, metres"}
  candidates: {type: int, default: 100, doc: "best-ranked grasps the filter passes to the collision check"}
root:
  selector: plan_grasp
  children:
    - sequence: first_try
      children:
        - behaviour: SampleGrasps
          params: {samples: $samples}
        - behaviour: FilterGrasps
          params: {min_score: $min_score, max_angle: $max_angle, top_k: $candidates}
        - behaviour: CloudCollisions
          params: {opening_margin: $opening_margin, pregrasp_distance: $pregrasp_distance}
        - behaviour: SelectReachable
          params: {pregrasp_distance: $pregrasp_distance}
    - sequence: wider_search
      children:
        - behaviour: SampleGrasps
          name: sample_more
          params: {samples: 600, seed: 1}
        - behaviour: FilterGrasps
          name: filter_wider
          params: {min_score: $min_score, max_angle: 90.0, top_k: $candidates}
        - behaviour: CloudCollisions
          name: check_wider
          params: {opening_margin: $opening_margin, pregrasp_distance: $pregrasp_distance}
        - behaviour: SelectReachable
          name: select_wider
          params: {pregrasp_distance: $pregrasp_distance}
