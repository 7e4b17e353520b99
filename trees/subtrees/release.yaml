# Open the hand over the bin and rise straight up (a joint move back to the
# printer's opening from the bin may sweep through the printer's wall).
name: release
description: Drop the object and rise clear of the bin.
root:
  timeout: finish_time
  seconds: 20.0
  child:
    sequence: finish
    children:
      - behaviour: Grip
        name: release
        params: {action: open, speed: 0.25}
      - behaviour: Retreat
        name: up_from_bin
        params: {dz: 0.1}
