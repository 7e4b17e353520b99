# Wait a while under a timeout, then record that it is done.
name: settle
params:
  seconds: {type: float, default: 0.5, minimum: 0.0, doc: "how long to wait, in seconds"}
  limit: {type: float, default: 2.0, minimum: 0.001, doc: "timeout on the wait, in seconds"}
ports:
  done: {direction: out, type: bool, doc: "true once the wait is over"}
root:
  sequence: settle_steps
  children:
    - timeout: bounded_wait
      seconds: $limit
      child:
        behaviour: Wait
        params: {seconds: $seconds}
    - behaviour: WriteBlackboard
      name: mark_done
      params: {key: done, value: true}
