# Execute the chosen grasp inside the printer: open, to the pre-grasp, straight
# in, close, lift off the bed, straight back out of the printer as far as its
# front and no further (further back, the wrist nears the base's axis, where the
# arm cannot follow a line), sideways towards the bin past the front post,
# check the hold, and carry the object to the bin watching that it stays in the
# fingers (a straight line, or a joint motion when the line cannot be followed;
# the held object is not in the arm's collision model, and a swing brought
# large objects against the post).  When a step fails, the hand lets go and backs out of the printer
# in a straight line before the attempt fails (a joint move from inside it may
# sweep through its walls).
name: printer_take_out
description: Take the object out of the printer with the chosen grasp and carry it to the bin.
params:
  front_x: {doc: "TCP x at which a held object is out of the printer's front, metres (default: Retreat's min_x, no bound)"}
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
          params: {action: pre_grasp, speed: 0.25}   # no contact: the 2F-140's full speed
        - behaviour: MoveToPregrasp
        - behaviour: ApproachGrasp
        - behaviour: Grip
          name: close
          params: {action: close, force: 40.0}
        - selector: lift_off_bed   # straight up; back and up where the palm, over the object, would meet the print head
          children:
            - behaviour: Retreat
              name: lift_up
              params: {dz: 0.04}
            - behaviour: Retreat
              name: lift_back
              params: {dx: -0.04, dz: 0.015}
        - behaviour: Retreat
          name: out_of_printer
          params: {dx: -0.4, dz: 0.04, min_x: $front_x}
        - behaviour: Retreat   # the held object, beyond the fingers, passes the front post on the bin's side, drawing back
          name: clear_of_printer  # as it goes: a gear box's shaft reaches 8 cm past the TCP
          params: {dx: -0.05, dy: -0.15, dz: 0.04}
        - behaviour: VerifyHold
        - parallel: transport
          policy: selected
          selected: [to_bin]
          children:
            - selector: to_bin   # a straight line keeps the held object away from the post; a joint swing when the line cannot be followed
              children:
                - behaviour: MoveToBin
                  name: line_to_bin
                  params: {path: line}
                - behaviour: MoveToBin
                  name: swing_to_bin
            - behaviour: VerifyHold
              name: watch_hold
              params: {watch: true}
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
