# Open the hand over the bin and rise straight up (a joint move back to the
# printer's opening from the bin may sweep through the printer's wall).  Where
# the rise leaves the arm's reach (a tall object carried high over a far bin),
# the hand goes back to the observation pose instead, by a joint motion that is
# checked against the cell's obstacles like every other.
name: release
description: Drop the object and rise clear of the bin (or, out of reach, go back to observe).
root:
  timeout: finish_time
  seconds: 20.0
  child:
    sequence: finish
    children:
      - behaviour: Grip
        name: release
        params: {action: open, speed: 0.25}
      - selector: clear_of_bin
        children:
          - behaviour: Retreat
            name: up_from_bin
            params: {dz: 0.1}
          - behaviour: MoveToJoints
            name: observe_from_bin
            params: {pose: observe}
