# A tree that names the plugin's TargetAllowed: the pick (a scripted stand-in
# here, so that the example runs without a cell) goes on only for an allowed class.
#   PYTHONPATH=examples/plugin bt-grasp run --plugin bt_grasp_pick_policy examples/plugin/trees/policy_pick.yaml --set target=gear_box
name: policy_pick
description: Check the requested class against the policy, then pick.
blackboard:
  target: vase
root:
  sequence: pick_if_allowed
  children:
    - behaviour: TargetAllowed
      name: policy
      params: {classes: [vase, nozzle]}
    - behaviour: SucceedAfter
      name: pick
      params: {ticks: 2}
