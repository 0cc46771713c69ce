"""What the simulator reports on /diagnostics, from its pure objects (no ROS)."""

from crane_sim.pacing import AnswerTiming, SampleClock
from crane_sim.plant import Plant
from crane_sim.sim_diagnostics import LockstepView, SimDiagnostics


def reporter(mode="realtime"):
    plant = Plant()
    samples = SampleClock(1000.0)
    return plant, samples, SimDiagnostics(mode, 1000.0, plant, samples, AnswerTiming(), 0.0)


def test_realtime_without_a_command_is_a_timeout_at_zero_newton():
    _, _, diag = reporter()
    problems, pairs, timed_out = diag.report(1.0, 0, None)
    assert problems == ["command timeout: no force_command received yet, applying 0 N"]
    assert timed_out and dict(pairs)["command_timeout"] == "true"
    assert dict(pairs)["applied_force_n"] == "0"


def test_counters_are_totals_but_a_problem_is_reported_only_in_the_window_it_happened():
    plant, samples, diag = reporter()
    plant.command(2.5)
    plant.command(float("nan"))
    samples.overruns = 1
    samples.max_late_ns = 3_000_000
    first = diag.report(0.5, 500, None)
    assert first.problems == [
        "1 overrun(s): backlog over max_catch_up skipped",
        "ignored 1 non-finite force_command(s)",
    ]
    values = dict(first.pairs)
    assert (values["rate_achieved_hz"], values["max_lateness_ms"]) == ("1000.0", "3.000")
    assert (values["applied_force_n"], values["commands_ignored_nonfinite"]) == ("2.5", "1")
    second = diag.report(1.0, 1000, None)
    assert second.problems == [] and not second.timed_out
    assert (dict(second.pairs)["overruns"], dict(second.pairs)["max_lateness_ms"]) == (
        "1",
        "0.000",
    )


def test_lockstep_says_what_it_waits_for_and_an_overdue_answer_comes_first():
    plant, _, diag = reporter("lockstep")
    waiting = diag.report(1.0, 0, LockstepView(False, False, 1.0, 0.0))
    assert waiting.problems == [
        "waiting for a joint_states subscriber and a force_command publisher"
    ]
    assert not waiting.timed_out
    plant.command(float("inf"))
    late = diag.report(2.0, 10, LockstepView(True, False, 0.2, 1.009))
    assert late.problems == [
        "command timeout: no answer to the sample stamped 1.009 s for 0.2 s",
        "ignored 1 non-finite force_command(s)",
    ]
    assert late.timed_out and dict(late.pairs)["answer_wait_s"] == "0.200"
    done = diag.report(3.0, 20, LockstepView(True, True, 5.0, 1.019))
    assert done.problems == [] and dict(done.pairs)["state"] == "finished"
