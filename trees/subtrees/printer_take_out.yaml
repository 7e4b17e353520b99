# Execute the chosen grasp inside the printer: open, to the pre-grasp, straight
# in, close, lift off the bed, straight back out of the printer, check the hold,
# and carry the object to the bin watching that it stays in the fingers.  When a
# step fails, the hand lets go and backs out of the printer in a straight line
# before the attempt fails (a joint move from inside it may sweep through its walls).
name: printer_take_out
description: Take the object out of the printer with the chosen grasp and carry it to the bin.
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
        - behaviour: Retreat
          name: lift_off_bed
          params: {dz: 0.04}
        - behaviour: Retreat
          name: out_of_printer
          params: {dx: -0.28, dz: 0.04}
        - behaviour: Retreat   # the held object, beyond the fingers, must clear the front posts before the move to the bin;
          # up as well as back: 8 cm straight back met an IK branch change near the arm's base (bench: 51 of 120 picks, now 84)
          name: clear_of_printer
          params: {dx: -0.04, dz: 0.04}
        - behaviour: VerifyHold
        - parallel: transport
          policy: selected
          selected: [to_bin]
          children:
            - behaviour: MoveToBin
              name: to_bin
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
            params: {dx: -0.2, dz: 0.02}
