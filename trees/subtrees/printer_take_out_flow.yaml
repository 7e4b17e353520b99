# Execute the chosen grasp inside the printer with the gripper acting while the
# arm moves (printer_take_out.yaml's steps, flowing): the fingers start opening
# for the grasp as the arm leaves for the pre-grasp, straight in, close at the
# speed the object allows, lift off the bed, straight back out of the printer as
# far as its front, then one joint swing to the bin that passes sideways by the
# front post without stopping (checked with the held object's box against the
# printer's posts; where it is refused, the sideways line and a straight line to
# the bin, as printer_take_out.yaml goes), letting go
# over the bin as the arm arrives, and a rise clear of the bin.  The lines are
# timed up to the joints' limits.  When a step fails, the hand lets go and backs
# out of the printer in a straight line before the attempt fails.
name: printer_take_out_flow
description: Take the object out of the printer with the chosen grasp, the gripper acting while the arm moves, and drop it in the bin.
params:
  front_x: {doc: "TCP x at which a held object is out of the printer's front, metres (default: Retreat's min_x, no bound)"}
  close_speed: {type: float, default: 0.25, minimum: 0.03, maximum: 0.25, doc: "finger speed of the close, m/s (the 2F-140's full speed: these parts are rigid and light)"}
  drop_height: {type: float, default: 0.05, minimum: 0.0, doc: "height of the release point above the bin's drop pose, metres"}
ports:
  grasp: {direction: in, type: PlannedGrasp, doc: "the chosen grasp"}
  target: {direction: in, type: str, doc: "the requested class (its bin)"}
root:
  selector: take_out_or_back_out
  children:
    - sequence: take_out
      children:
        - behaviour: Grip
          name: open_for_grasp
          params: {action: pre_grasp, speed: 0.25, wait: false}   # no contact: the 2F-140's full speed, while the arm moves
        - behaviour: MoveToPregrasp
        - behaviour: AwaitGripper   # the fingers must be open before the hand goes in
          name: opened
        - behaviour: ApproachGrasp
          params: {tight: true}
        - behaviour: Grip
          name: close
          params: {action: close, force: 40.0, speed: $close_speed}
        - selector: lift_off_bed   # straight up; back and up where the palm, over the object, would meet the print head
          children:
            - behaviour: Retreat
              name: lift_up
              params: {dz: 0.04, tight: true}
            - behaviour: Retreat
              name: lift_back
              params: {dx: -0.04, dz: 0.015, tight: true}
        - behaviour: Retreat
          name: out_of_printer
          params: {dx: -0.4, dz: 0.04, min_x: $front_x, tight: true}
        - behaviour: VerifyHold
        - selector: to_bin
          children:
            - parallel: swing_and_drop   # one joint swing, sideways past the front post without stopping there, the held object's box checked
              children:
                - behaviour: MoveToBin
                  name: swing_to_bin
                  params: {height: $drop_height, via: [-0.05, -0.15, 0.04]}
                - behaviour: ReleaseOverBin   # watches the hold, and lets go over the bin as the arm arrives
                  params: {height: $drop_height}
            - sequence: past_the_post   # the swing refused: sideways past the front post, then a straight line
              children:
                - behaviour: VerifyHold   # a slip on the swing fails the take-out as one (no second way to the bin)
                  name: still_holding
                - behaviour: Retreat
                  name: clear_of_printer
                  params: {dx: -0.05, dy: -0.15, dz: 0.04, tight: true}
                - parallel: line_and_drop
                  children:
                    - behaviour: MoveToBin
                      name: line_to_bin
                      params: {height: $drop_height, path: line}
                    - behaviour: ReleaseOverBin
                      name: release_after_line
                      params: {height: $drop_height}
        - behaviour: Retreat
          name: up_from_bin
          params: {dz: 0.1, tight: true}
        - behaviour: AwaitGripper
          name: let_go
    - force_failure: then_fail   # the attempt failed: let go and leave the printer the way the hand came, then fail it
      child:
        sequence: back_out_of_printer
        children:
          - behaviour: Grip
            name: let_go
            params: {action: open, speed: 0.25}
          - behaviour: Retreat
            name: back_out
            params: {dx: -0.4, dz: 0.02, min_x: $front_x}
