# Execute the chosen grasp inside the printer: open, to the pre-grasp, straight
# in, close, lift off the bed, straight back out of the printer, check the hold,
# and carry the object to the bin watching that it stays in the fingers.
name: printer_take_out
description: Take the object out of the printer with the chosen grasp and carry it to the bin.
root:
  sequence: take_out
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
      params: {dx: -0.36, dz: 0.04}   # the held object, beyond the fingers, must clear the front posts before the move to the bin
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
