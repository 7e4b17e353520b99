# Execute the chosen grasp on the table with the gripper acting while the arm
# moves: the fingers start opening for the grasp as the arm leaves for the
# pre-grasp (no wider than the opening the grasp's checks cleared), through the
# pre-grasp without stopping and straight in,
# close at the speed the object allows, then one motion lifts it straight up and,
# without stopping, carries it over its class' bin (a blended joint motion) and
# ends at the observation pose (the tool turned over the bin as makes that
# quickest), while the fingers let go as the hand passes
# the bin (only as wide as letting go needs) and the hold is watched until then.
# Where the hand never came slow enough over the bin to let go, it goes back to
# the bin, stops, opens and returns, as grasp_and_bin.yaml and pick_tabletop.yaml do.
name: grasp_and_bin_flow
description: Pick with the chosen grasp, the gripper acting while the arm moves; through the bin back to observe without stopping.
params:
  close_speed: {type: float, default: 0.25, minimum: 0.03, maximum: 0.25, doc: "finger speed of the close, m/s (the 2F-140's full speed: these parts are rigid and light)"}
  lift: {type: float, default: 0.2, minimum: 0.0, doc: "how far above the grasp the lift rises straight up before the carry turns to the bin, metres"}
  close_ahead: {type: float, default: 0.2, minimum: 0.0, maximum: 0.5, doc: "how long before the arm is due at the grasp the fingers may start closing, seconds (0: as it arrives)"}
  drop_height: {type: float, default: 0.05, minimum: 0.0, doc: "height of the release point above the bin's drop pose, metres"}
  release_speed: {doc: "how slow the hand must be over the bin to let go, m/s"}
  rise: {type: float, default: 0.0, minimum: 0.0, doc: "how far above the release point the motion passes before it turns back to observe, metres (0: straight back)"}
ports:
  grasp: {direction: in, type: PlannedGrasp, doc: "the chosen grasp"}
  target: {direction: in, type: str, doc: "the requested class (its bin)"}
root:
  sequence: grasp_and_carry
  children:
    - behaviour: Grip
      name: open_for_grasp
      params: {action: pre_grasp, speed: 0.25, wait: false}   # no contact: the 2F-140's full speed, while the arm moves
    - parallel: approach_and_close
      children:
        - behaviour: ApproachGrasp   # to the pre-grasp and on along the straight approach without stopping; stopped should the fingers still be opening
          params: {tight: true, via_pregrasp: true}
        - behaviour: Grip   # starts closing as the arm arrives, the fingers still wider than the grasp until it has
          name: close
          params: {action: close, force: 40.0, speed: $close_speed, at_arrival: true, ahead: $close_ahead}
    - behaviour: VerifyHold   # the object in the hand: the carry's checks take its box
    - selector: carry
      children:
        - parallel: carry_and_drop
          children:
            - behaviour: MoveToBin
              name: through_bin
              params: {height: $drop_height, then: observe, rise: $rise, lift: $lift, turn: true}   # the lift flows into the carry
            - behaviour: ReleaseOverBin   # watches the hold, and lets go over the bin while the arm still moves
              params: {height: $drop_height, max_speed: $release_speed}
        - sequence: drop_at_rest   # still holding (the hand never came slow enough over the bin): to the bin, stop, open, back
          children:
            - behaviour: VerifyHold   # a slip fails the carry, and the attempt looks again
              name: still_holding
            - parallel: transport
              policy: selected
              selected: [to_bin]
              children:
                - behaviour: MoveToBin
                  name: to_bin
                  params: {height: $drop_height, lift: $lift, turn: true}   # straight up first where the hand is still low
                - behaviour: VerifyHold
                  name: watch_hold
                  params: {watch: true}
            - behaviour: Grip
              name: drop
              params: {action: open, speed: 0.25}
            - behaviour: MoveToJoints
              name: back_to_observe
              params: {pose: observe}
    - behaviour: AwaitGripper
      name: let_go
