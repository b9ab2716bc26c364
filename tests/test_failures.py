"""What counts as a closed-loop failure, and which comes first."""

from robotmaze.control import rollout
from robotmaze.experiments import summaries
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


def test_a_run_follows_only_with_every_decision_right_and_no_incident():
    ok = {"sequence_accuracy": 1.0, "collisions": 0, "off_course": 0}
    assert summaries.follows(ok)
    assert not summaries.follows({**ok, "sequence_accuracy": 0.75})
    assert not summaries.follows({**ok, "sequence_accuracy": None})
    assert not summaries.follows({**ok, "collisions": 1})
    assert not summaries.follows({**ok, "off_course": 2})


def test_summaries_of_runs():
    assert summaries.mean_var([1.0, 2.0, 3.0]) == {"mean": 2.0, "var": 2 / 3}
    assert summaries.mean_of_scored([None, 0.5, 1.0]) == 0.75
    assert summaries.mean_of_scored([None]) is None
    assert summaries.format_value(None) == "-" and summaries.format_value(0.5) == "0.500"
    assert summaries.format_value(389.0, 0) == "389"


def test_only_the_best_and_worst_runs_keep_their_rollouts():
    runs = [{"score": s, "rollout": f"log {s}"} for s in (3, 1, 4, 2)]

    def forget(run):
        run["rollout"] = None

    best = summaries.keep_best(runs, lambda r: r["score"], forget, worst_too=True)
    assert best["score"] == 4
    assert [r["rollout"] for r in runs] == [None, "log 1", "log 4", None]
    assert summaries.keep_best(runs, lambda r: r["score"], forget) is best
    assert [r["rollout"] for r in runs] == [None, None, "log 4", None]
