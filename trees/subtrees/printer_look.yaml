# To the observation pose (backing out of the printer first when the direct joint
# move is blocked), a frame, the target's mask, its cloud N_f and the workspace
# cloud K_d.  A detection miss or a bad frame is looked at again once.
name: printer_look
description: Observe the printer, detect the target, build the object's and the workspace's clouds.
params:
  detector: {}   # Detect's weights
  front_x: {doc: "TCP x at which the hand is out of the printer's front, metres (default: Retreat's min_x, no bound)"}
ports:
  target: {direction: in, type: str, doc: "the requested class"}
  frame: {direction: out, type: RGBDFrame, doc: "the frame the target was found in"}
  target_mask: {direction: out, type: "(H, W) bool", doc: "the target's pixels"}
  detections: {direction: out, type: "list[Detection]", doc: "every detection of the frame"}
  object_cloud: {direction: out, type: "(M, 3) float", doc: "the target's points N_f, base frame, metres"}
  object_normals: {direction: out, type: "(M, 3) float", doc: "their unit normals"}
  workspace_cloud: {direction: out, type: "(K, 3) float", doc: "the workspace's points K_d, base frame, metres"}
root:
  sequence: look_and_segment
  children:
    - retry: find_target
      attempts: 2
      child:
        sequence: look
        children:
          - selector: to_observe
            children:
              - behaviour: MoveToJoints
                name: go_observe
                params: {pose: observe}
              - sequence: back_out_first   # from inside the printer a joint move may sweep through it
                children:
                  - behaviour: Retreat
                    name: back_out
                    params: {dx: -0.4, dz: 0.02, min_x: $front_x}
                  - behaviour: MoveToJoints
                    name: then_observe
                    params: {pose: observe}
              - sequence: fingers_in_first   # the hand empty beside the printer (a slip on the way to the bin): the fingers wide open, every joint path to observe sweeps them through its wall
                children:
                  - behaviour: Grip
                    name: fingers_in
                    params: {action: open, width: 0.02, speed: 0.25}
                  - behaviour: MoveToJoints
                    name: observe_fingers_in
                    params: {pose: observe}
          - behaviour: Observe
          - behaviour: Detect
            params: {weights: $detector}
    - behaviour: ObjectCloud
    - behaviour: WorkspaceCloud
      params: {voxel: 0.006}   # about 11,000 points of the printer's frame
