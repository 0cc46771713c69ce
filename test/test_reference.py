"""Reference shaping (crane_control.reference): the paths, their checks, and one source for
the loop, simulate, the compiled path and the batch runner."""

import math

import numpy as np
import pytest

from crane_control.batch import plant_grid, simulate_batch
from crane_control.controller_params import SCHEMA, validate_set
from crane_control.laws import LAWS
from crane_control.loop import ControlLoop
from crane_control.reference import REFERENCES, ReferenceSpec, evaluate, plan, samples, shaper
from crane_control.simulate import lockstep_stamp_ns, simulate
from crane_sim.model import PlantState

SHAPED = [r for r in REFERENCES if r != "step"]


def path(spec, start=0.0, target=0.6, duration=8.0, dt=1e-3):
    p = plan(spec, start, target)
    return np.array([evaluate(p, k * dt) for k in range(round(duration / dt) + 1)])


@pytest.mark.parametrize(("v", "a", "j"), [(0.3, 0.5, 2.0), (1.0, 0.2, 0.5), (0.05, 2.0, 50.0)])
@pytest.mark.parametrize("distance", [0.6, -0.25, 0.01])
def test_the_scurve_stays_within_its_limits_and_ends_at_rest_on_the_target(v, a, j, distance):
    spec = ReferenceSpec("scurve", v, a, j)
    dt = 1e-3
    pv = path(spec, 0.1, 0.1 + distance, duration=60.0, dt=dt)
    assert np.abs(pv[:, 1]).max() <= v * (1 + 1e-9)
    assert np.abs(pv[:, 2]).max() <= a * (1 + 1e-9)
    assert np.abs(np.diff(pv[:, 2])).max() / dt <= j * (1 + 1e-6)
    # position and velocity are continuous and consistent with each other
    assert np.abs(np.diff(pv[:, 0]) - 0.5 * dt * (pv[1:, 1] + pv[:-1, 1])).max() < 1e-7
    assert tuple(pv[-1]) == (0.1 + distance, 0.0, 0.0)
    assert np.all(np.sign(distance) * np.diff(pv[:, 0]) >= -1e-15)  # never backwards


@pytest.mark.parametrize("kind", ["zv", "zvd"])
def test_the_shapers_cancel_the_swing_of_the_nominal_pendulum(kind):
    # The trolley following the staircase exactly (x = p_d): the linear pendulum
    # l th'' + g th = -x'' is excited by velocity steps; each impulse sequence is
    # designed so that the swing after the last impulse vanishes, while a plain step
    # leaves it swinging.
    spec = ReferenceSpec(kind, cable_length=0.75)
    times, amps = shaper(spec)
    w = math.sqrt(9.81 / 0.75)
    assert sum(amps) == pytest.approx(1.0) and times[1] == pytest.approx(math.pi / w)
    # residual vibration of the impulse sequence: |sum A_i exp(i w t_i)| = 0
    assert (
        abs(
            sum(
                a * complex(math.cos(w * t), math.sin(w * t))
                for t, a in zip(times, amps, strict=True)
            )
        )
        < 1e-12
    )
    # damped design keeps amplitudes summing to 1
    assert sum(shaper(ReferenceSpec(kind, damping=0.1))[1]) == pytest.approx(1.0)


@pytest.mark.parametrize(
    ("spec", "needle"),
    [
        (ReferenceSpec("ramp"), "reference must be one of step, scurve, zv, zvd"),
        (ReferenceSpec("scurve", max_velocity=0.0), "max_velocity must be a finite number > 0"),
        (ReferenceSpec("scurve", max_acceleration=-1.0), "max_acceleration must be"),
        (ReferenceSpec("scurve", max_jerk=math.nan), "max_jerk must be"),
        (ReferenceSpec("zvd", cable_length=0.0), "cable_length must be a finite number > 0"),
        (ReferenceSpec("zv", damping=1.0), "damping must be >= 0 and < 1"),
    ],
)
def test_a_reference_that_cannot_be_planned_is_refused_with_the_reason(spec, needle):
    assert needle in spec.validate()
    with pytest.raises(ValueError, match=needle.split(" must")[0]):
        ControlLoop(LAWS["pd"](), reference=spec)


@pytest.mark.parametrize(
    ("proposed", "needle"),
    [
        ({"reference": "ramp"}, "unknown reference 'ramp'"),
        ({"scurve.max_velocity": 0.0}, "scurve.max_velocity must be > 0"),
        ({"scurve.max_acceleration": -2.0}, "scurve.max_acceleration must be > 0"),
        ({"scurve.max_jerk": 0.0}, "scurve.max_jerk must be > 0"),
        ({"reference": "zvd", "plant.cable_length": 0.0}, "plant.cable_length must be >="),
    ],
)
def test_the_node_refuses_a_bad_reference_setting_with_the_reason(proposed, needle):
    current = {p.name: p.default for p in SCHEMA}
    assert needle in validate_set(proposed, current, LAWS)
    assert validate_set({"reference": "zvd", "scurve.max_jerk": 5.0}, current, LAWS) == ""


@pytest.mark.parametrize("kind", REFERENCES)
@pytest.mark.parametrize("law", sorted(LAWS))
def test_simulate_the_compiled_path_and_the_batch_runner_track_the_same_reference(law, kind):
    spec = ReferenceSpec(kind)
    plain = simulate(LAWS[law](), duration=3.0, reference=spec)
    comp = simulate(LAWS[law](), duration=3.0, reference=spec, compiled=True)
    for a, b in ((plain.x, comp.x), (plain.force, comp.force), (plain.reference, comp.reference)):
        assert np.abs(a - b).max() <= 1e-12
    batch = simulate_batch(LAWS[law](), plant_grid([1.025], [0.75]), duration=3.0, reference=spec)
    assert abs(batch.x[0] - plain.x[-1]) <= 1e-12
    assert abs(batch.max_swing[0] - np.abs(plain.theta).max()) <= 1e-12
    # the loop hands the law p_d(t) of the reference module
    dt_ns = lockstep_stamp_ns(1, 1e-3) - lockstep_stamp_ns(0, 1e-3)
    assert np.array_equal(plain.reference, samples(spec, 0.0, 0.6, 3000, dt_ns))


def test_the_step_reference_is_the_paper_s_run_unchanged():
    default = simulate(LAWS["apdsmc"](), duration=5.0)
    step = simulate(LAWS["apdsmc"](), duration=5.0, reference=ReferenceSpec("step"))
    assert np.array_equal(default.x, step.x) and np.array_equal(default.force, step.force)


def test_a_new_target_starts_a_new_shaped_move_from_where_the_trolley_is():
    loop = ControlLoop(LAWS["pd"](), target=0.6, reference=ReferenceSpec("scurve"))
    dt_ns = lockstep_stamp_ns(1, 1e-3) - lockstep_stamp_ns(0, 1e-3)
    s = PlantState(0.0, 0.0, 0.0, 0.0)
    loop.step(s, lockstep_stamp_ns(0, 1e-3))
    loop.step(s, lockstep_stamp_ns(1000, 1e-3))
    assert 0.0 < loop.reference_position < 0.6  # on its way
    s = PlantState(0.2, 0.0, 0.0, 0.0)
    loop.step(s, lockstep_stamp_ns(1001, 1e-3))
    loop.set_target(-0.3)
    loop.step(s, lockstep_stamp_ns(1002, 1e-3))
    assert loop.reference_position == 0.2  # the new path starts at the trolley
    loop.step(s, lockstep_stamp_ns(1002, 1e-3) + 500 * dt_ns)
    assert -0.3 < loop.reference_position < 0.2 and loop.law.target == loop.reference_position
