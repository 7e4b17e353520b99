# A tree of scripted behaviours only: it runs before any robot code exists.
# Run it with:  bt-grasp run trees/example.yaml
name: example
description: >
  Write a target, retry a flaky step, wait under a timeout, and fall back
  when a check fails; a subtree does the waiting with its own parameters.
blackboard:
  target: vase
root:
  sequence: demo
  children:
    - behaviour: CopyBlackboard
      name: choose_target
      params: {source: target, target: chosen}
    - retry: retry_flaky
      attempts: 3
      child:
        behaviour: FailThenSucceed
        name: flaky
        params: {failures: 2}
    - selector: check_or_fallback
      children:
        - behaviour: CheckBlackboard
          name: is_mug
          params: {key: chosen, op: "==", value: mug}
        - subtree: subtrees/settle.yaml
          name: settle
          params: {seconds: 0.3}
          remap: {done: settled}
    - guard: only_if_settled
      key: settled
      op: "=="
      value: true
      child:
        behaviour: SucceedAfter
        name: finish
        params: {ticks: 1}
