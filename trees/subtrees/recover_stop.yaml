# Go on after a protective stop, as an operator would: a pick that met
# something on its way (a finger on a part hidden under the pile) stopped the
# arm; wait until the controller lets the stop be unlocked, unlock it, and back
# the hand out the way it came in, along the approach (the TCP's z), so that
# the next look and motion start clear of what it touched (straight up where
# that way is blocked).  An arm that is not stopped passes at once.
name: recover_stop
description: Unlock a protective stop and back the hand out along its approach (nothing when the arm is not stopped).
root:
  selector: recover_stop
  children:
    - behaviour: ArmReady
    - sequence: after_stop
      children:
        - behaviour: UnlockStop
        - selector: back_away
          children:
            - behaviour: Retreat
              name: back_out
              params: {frame: tcp, dz: -0.1}   # 10 cm back along the approach
            - behaviour: Retreat
              name: straight_up
              params: {dz: 0.1}   # where backing out has no IK or meets a bin: straight up
