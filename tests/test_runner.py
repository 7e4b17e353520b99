"""The runner: clock-driven timeouts, interruption, contained exceptions, typed errors, limits, statistics."""

from __future__ import annotations

from py_trees.common import Status

from behaviours import default_registry
from bt_grasp.tree import ErrorCode, Leaf, Runner, SimulatedClock, load_tree
from conftest import REPO, run_tree


class Recorder(Leaf):
    """Runs forever and records its lifecycle calls (a test double of a motion behaviour)."""

    calls: list[str] = []

    def initialise(self) -> None:
        Recorder.calls.append("initialise")

    def update(self) -> Status:
        return Status.RUNNING

    def terminate(self, new_status: Status) -> None:
        Recorder.calls.append(f"terminate:{new_status.name}")


class BadSetup(Leaf):
    """Raises in setup, as a behaviour missing its device would."""

    def setup(self, **kwargs) -> None:
        raise RuntimeError("no camera in this cell")

    def update(self) -> Status:
        return Status.SUCCESS


def registry_with_doubles():
    registry = default_registry()
    registry.register(Recorder)
    registry.register(BadSetup)
    return registry


def test_timeout_uses_the_run_clock(load):
    tree = load("""
        root:
          timeout: limit
          seconds: 0.5
          child: {behaviour: Wait, params: {seconds: 2.0}}
    """)
    result, _ = run_tree(tree, tick_rate=10)
    assert (result.status, result.error, result.node) == ("FAILURE", ErrorCode.TIMEOUT, "/limit")
    assert result.ticks == 6 and abs(result.time - 0.5) < 1e-9
    assert result.message == "timed out after 0.5 s"


def test_timeout_does_not_fire_when_the_child_finishes_in_time(load):
    tree = load("""
        root:
          timeout: limit
          seconds: 1.0
          child: {behaviour: Wait, params: {seconds: 0.3}}
    """)
    result, _ = run_tree(tree, tick_rate=10)
    assert result.succeeded and abs(result.time - 0.3) < 1e-9


def test_timeout_counts_clock_seconds_not_ticks(load):
    text = """
        root:
          timeout: limit
          seconds: 0.5
          child: {behaviour: SucceedAfter, params: {ticks: 100}}
    """
    fast, _ = run_tree(load(text), tick_rate=100)
    slow, _ = run_tree(load(text), tick_rate=4)
    assert fast.error is slow.error is ErrorCode.TIMEOUT
    assert (fast.ticks, slow.ticks) == (51, 3)


class InterruptingClock(SimulatedClock):
    """A simulated clock that raises KeyboardInterrupt (Ctrl-C) once it reaches a time."""

    def __init__(self, at: float):
        super().__init__()
        self.at = at

    def advance_to(self, t: float) -> None:
        if t >= self.at:
            raise KeyboardInterrupt
        super().advance_to(t)


def test_interrupt_terminates_running_behaviours(write_tree):
    Recorder.calls = []
    path = write_tree("""
        root:
          parallel: both
          children:
            - behaviour: Recorder
              name: arm
            - behaviour: SucceedAfter
              params: {ticks: 100}
    """)
    tree = load_tree(path, registry_with_doubles())
    result = Runner(tree, InterruptingClock(0.3), tick_rate=10).run()
    assert result.error is ErrorCode.INTERRUPTED and result.status == "INVALID"
    assert result.exit_code == 130
    assert Recorder.calls == ["initialise", "terminate:INVALID"]
    assert all(obj.status == Status.INVALID for obj in tree.objects)


def test_exception_in_a_behaviour_fails_that_node_and_the_fallback_recovers(load):
    tree = load("""
        root:
          selector: try
          children:
            - behaviour: Raise
              name: broken
              params: {message: sensor exploded}
            - behaviour: SucceedAfter
              name: fallback
              params: {ticks: 0}
    """)
    result, text = run_tree(tree)
    assert result.succeeded
    assert [(e.path, e.message) for e in result.exceptions] == [("/try/broken", "RuntimeError in update(): sensor exploded")]
    assert "   0.000 s  INVALID -> FAILURE  /try/broken -- RuntimeError in update(): sensor exploded\n" in text


def test_exception_without_fallback_is_reported_with_its_path(load):
    for during in ("initialise", "update", "terminate"):
        tree = load(f"""
            root:
              sequence: s
              children:
                - behaviour: Raise
                  name: broken
                  params: {{during: {during}}}
        """)
        result, _ = run_tree(tree)
        assert (result.status, result.error, result.node) == ("FAILURE", ErrorCode.EXCEPTION, "/s/broken"), during
        assert result.message == f"RuntimeError in {during}(): scripted exception"


def test_exception_escaping_a_composite_stops_the_tree(load):
    tree = load("""
        root:
          sequence: s
          children:
            - behaviour: SucceedAfter
              params: {ticks: 5}
    """)

    def broken_tick():
        raise ValueError("composite bug")
        yield  # pragma: no cover

    tree.root.tick = broken_tick
    result, _ = run_tree(tree)
    assert (result.status, result.error, result.node) == ("FAILURE", ErrorCode.EXCEPTION, "/s")
    assert "composite bug" in result.message


def test_setup_failure_is_reported_not_raised(write_tree):
    tree = load_tree(write_tree("root:\n  behaviour: BadSetup\n"), registry_with_doubles())
    result = Runner(tree).run()
    assert (result.status, result.error, result.node) == ("FAILURE", ErrorCode.EXCEPTION, "/BadSetup")
    assert result.message == "RuntimeError in setup(): no camera in this cell"


def test_typed_error_code_comes_from_the_failing_leaf(load):
    tree = load("""
        root:
          sequence: pick
          children:
            - behaviour: SucceedAfter
              name: observe
              params: {ticks: 1}
            - retry: retry_detect
              attempts: 3
              child:
                behaviour: Fail
                name: detect
                params: {code: detection_miss, message: no vase in view}
    """)
    result, _ = run_tree(tree)
    assert (result.error, result.node, result.message) == (ErrorCode.DETECTION_MISS, "/pick/retry_detect/detect", "no vase in view")
    assert result.stats["/pick/retry_detect/detect"].failures == 3
    assert result.stats["/pick/retry_detect/detect"].ticks == 3
    assert result.exit_code == 1


def test_inverter_failure_is_reported_at_the_inverter(load):
    tree = load("""
        root:
          inverter: not_done
          child: {behaviour: SucceedAfter, params: {ticks: 0}}
    """)
    result, _ = run_tree(tree)
    assert (result.error, result.node) == (ErrorCode.FAILED, "/not_done")


def test_guard_compares_blackboard_data(load):
    text = """
        blackboard: {attempts_left: 2}
        root:
          guard: while_attempts
          key: attempts_left
          op: ">"
          value: 0
          child: {behaviour: SucceedAfter, params: {ticks: 1}}
    """
    assert run_tree(load(text))[0].succeeded
    result, _ = run_tree(load(text, blackboard={"attempts_left": 0}))
    assert (result.error, result.node, result.message) == (ErrorCode.FAILED, "/while_attempts", "guard false: /attempts_left > 0")


def test_limits_stop_the_tree(load):
    text = "root:\n  behaviour: SucceedAfter\n  params: {ticks: 1000}\n"
    by_ticks, _ = run_tree(load(text), max_ticks=5)
    assert (by_ticks.status, by_ticks.error, by_ticks.ticks) == ("INVALID", ErrorCode.LIMIT, 5)
    by_time, _ = run_tree(load(text), max_time=1.0, tick_rate=10)
    assert by_time.error is ErrorCode.LIMIT and by_time.ticks == 11


def test_statistics_count_ticks_and_outcomes(load):
    tree = load("""
        root:
          retry: r
          attempts: 3
          child: {behaviour: FailThenSucceed, name: flaky, params: {failures: 2}}
    """)
    result, _ = run_tree(tree)
    flaky = result.stats["/r/flaky"]
    assert (flaky.ticks, flaky.failures, flaky.successes) == (3, 2, 1)
    assert result.stats["/r"].busy_s >= flaky.busy_s > 0


def test_runs_share_no_blackboard(load):
    text = """
        root:
          sequence: s
          children:
            - behaviour: CheckBlackboard
              params: {key: mark, op: is_unset}
            - behaviour: WriteBlackboard
              params: {key: mark, value: 1}
    """
    assert run_tree(load(text))[0].succeeded
    assert run_tree(load(text))[0].succeeded


def test_subtree_keys_are_private_unless_remapped(registry):
    tree = load_tree(REPO / "trees" / "example.yaml", registry)
    runner = Runner(tree)
    assert runner.run().succeeded
    assert runner.blackboard["/settled"] is True  # remapped from the subtree's 'done'
    assert "/done" not in runner.blackboard


def test_the_text_is_deterministic(registry):
    texts = {run_tree(load_tree(REPO / "trees" / "example.yaml", registry), seed=3)[1] for _ in range(2)}
    assert len(texts) == 1


def test_example_tree_text(registry):
    result, text = run_tree(load_tree(REPO / "trees" / "example.yaml", registry))
    assert result.succeeded and result.ticks == 7
    assert text.splitlines()[:6] == [
        "   0.000 s  INVALID -> RUNNING  /demo",
        "   0.000 s  INVALID -> SUCCESS  /demo/choose_target -- /target -> /chosen",
        "   0.000 s  INVALID -> RUNNING  /demo/retry_flaky -- attempt failed [status: 1 failure from 3]",
        "   0.000 s  INVALID -> FAILURE  /demo/retry_flaky/flaky -- failure 1 of 2",
        "   0.100 s  FAILURE -> FAILURE  /demo/retry_flaky/flaky -- failure 2 of 2",
        "   0.200 s  RUNNING -> SUCCESS  /demo/retry_flaky -- succeeded [status: 2 failure from 3]",
    ]
    assert text.rstrip().endswith("result: SUCCESS (7 ticks, t=0.600 s)")
