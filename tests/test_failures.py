"""What counts as a closed-loop failure, and which comes first."""

from robotmaze.control import rollout
from robotmaze.world.trajectory import Event, Trajectory


def _log(events, steps=3000, collisions=()):
    log = Trajectory.empty(steps)
    log.collisions[list(collisions)] = True
    log.events = events
    return log


def _loops(n, start=100, every=380):
    events = []
    for k in range(n):
        events.append(Event(start + k * every, "stem_pass"))
        events.append(Event(start + k * every + 40, "decision", "RL"[k % 2]))
    return events


def test_alternating_run_has_no_failure():
    assert rollout.first_failure(_log(_loops(7))) is None


def test_each_kind_is_found():
    events = _loops(7)
    repeated = [e if e.kind != "decision" or e.step != 100 + 380 + 40
                else Event(e.step, "decision", "R") for e in events]  # fmt: skip
    assert rollout.first_failure(_log(repeated)) == (100 + 380 + 40, "repeated_decision")
    assert rollout.first_failure(_log(events, collisions=[500, 501])) == (500, "collision")
    off = sorted([*events, Event(900, "off_course", "stem backwards")], key=lambda e: e.step)
    assert rollout.first_failure(_log(off)) == (900, "off_course")
    assert rollout.first_failure(_log(_loops(2))) == (100 + 380 + rollout.STALL_STEPS, "stall")


def test_the_earliest_failure_wins():
    events = sorted([*_loops(7), Event(1200, "off_course", "x")], key=lambda e: e.step)
    assert rollout.first_failure(_log(events, collisions=[800])) == (800, "collision")


def test_alternation_accuracy():
    assert rollout.alternation_accuracy("RLRL") == 1.0
    assert rollout.alternation_accuracy("RRLL") == 1 / 3
    assert rollout.alternation_accuracy("R") is None
