# Execute the chosen grasp on the table: open, to the pre-grasp, straight in,
# close, lift, check the hold, and carry the object to its class' bin watching
# that it stays in the fingers.
name: grasp_and_bin
description: Pick the object with the chosen grasp and carry it to its bin.
params:
  unbinned: {doc: "an object of a class no bin takes: refuse, or drop it in the bin nearest the hand"}
ports:
  grasp: {direction: in, type: PlannedGrasp, doc: "the chosen grasp"}
  target: {direction: in, type: str, doc: "the requested class (its bin)"}
root:
  sequence: grasp_and_carry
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
      name: lift
      params: {dz: 0.2}
    - behaviour: VerifyHold
    - parallel: transport
      policy: selected
      selected: [to_bin]
      children:
        - behaviour: MoveToBin
          name: to_bin
          params: {unbinned: $unbinned}
        - behaviour: VerifyHold
          name: watch_hold
          params: {watch: true}
