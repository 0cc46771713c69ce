"""The simulator's stepping logic without ROS: state, held force, command timeout, time.

:class:`Plant` is what the ``crane_sim`` node wraps. It owns the crane state, the physical
parameters, the zero-order hold of the latest force command, the command-timeout watchdog,
the payload disturbance schedule, resets and kicks, and the plant time. The node only
translates messages into calls and decides *when* to step (the wall clock in ``realtime``
mode, the controller's answer in ``lockstep`` mode). Plain floats on the per-step path.

Time
----
The plant time ``t`` [s] is ``steps * dt``: it restarts at 0 on :meth:`Plant.reset`, and
the disturbance window is measured on it. The command timeout is measured on a second
step counter that never restarts, so a reset does not make an old command look fresh.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, replace

from crane_sim.model import (
    PARAM_UNITS,
    REST,
    CraneParams,
    PayloadPulse,
    PlantState,
    check_range,
    kick,
    rk4_step,
    validate_params,
)

MODES = ("realtime", "lockstep")
"""Clock modes of the simulator node (parameter ``mode``)."""

DEFAULT_TICKS_PER_STEP = 2
"""Realtime, spun by another executor than run_nodes' loop: pacing-timer ticks per step."""


@dataclass(frozen=True, slots=True)
class Setting:
    """One simulator parameter beside the crane's physical ones: what the node declares
    (type from ``default``: float, int or str; ``floating_point_range`` / ``integer_range``
    from ``lo``, ``hi``) and what :func:`validate_settings` checks, from one table."""

    name: str
    default: float | int | str
    unit: str
    description: str
    lo: float = 0.0  # inclusive bounds (numbers only)
    hi: float = 0.0
    read_only: bool = False
    choices: tuple[str, ...] = ()  # strings only


SETTINGS: tuple[Setting, ...] = (
    Setting("initial_x", 0.0, "m", "initial trolley position x", -10.0, 10.0),
    Setting("initial_x_dot", 0.0, "m/s", "initial trolley velocity", -10.0, 10.0),
    Setting("initial_theta", 0.0, "rad", "initial swing angle", -math.pi, math.pi),
    Setting("initial_theta_dot", 0.0, "rad/s", "initial swing rate", -20.0, 20.0),
    Setting(
        "rate", 1000.0, "Hz", "plant steps (and joint_states samples) per second", 1.0, 1e4,
        read_only=True,
    ),
    Setting(
        "mode", "realtime", "",
        "clock: realtime steps on the wall clock; lockstep waits for each answer",
        read_only=True, choices=MODES,
    ),
    Setting(
        "command_timeout", 0.05, "s",
        "apply 0 N when no force_command came for this long; 0 = never", 0.0, 10.0,
    ),
    Setting(
        "ticks_per_step", DEFAULT_TICKS_PER_STEP, "ticks",
        "realtime, only when another executor than run_nodes' loop spins the node: "
        "pacing timer ticks per step (more: steps closer to their deadline, more CPU)",
        1, 10, read_only=True,
    ),
    Setting(
        "max_catch_up", 0.25, "s",
        "realtime: longest backlog stepped after a pause, else resync", 0.0, 10.0,
    ),
    Setting(
        "disturbance_force", 0.0, "N", "horizontal force on the payload during the window",
        -100.0, 100.0,
    ),
    Setting(
        "disturbance_start", 8.0, "s", "start of the disturbance, from start/reset", 0.0, 1e4
    ),
    Setting("disturbance_end", 9.0, "s", "end of the disturbance, from start/reset", 0.0, 1e4),
    Setting("kick_theta_dot", 0.1, "rad/s", "swing rate added by ~/kick", -10.0, 10.0),
    Setting(
        "lockstep_steps", 0, "steps", "lockstep: exit after this many steps; 0 = no limit",
        0, 2**31 - 1, read_only=True,
    ),
    Setting(
        "start_min_subscribers", 0, "subscribers",
        "realtime: joint_states subscribers to wait for before the first sample "
        "(0 = start at once)", 0, 100, read_only=True,
    ),
    Setting(
        "lockstep_min_subscribers", 1, "subscribers",
        "lockstep: joint_states subscribers to wait for", 0, 100, read_only=True,
    ),
)  # fmt: skip
"""The simulator's settings; its physical parameters are :class:`CraneParams`' (ranges
:data:`crane_sim.model.PARAM_RANGES`)."""

SETTINGS_BY_NAME = {s.name: s for s in SETTINGS}


def parameter_names() -> frozenset[str]:
    """Every parameter the ``crane_sim`` node declares (beside rclpy's own)."""
    return frozenset(PARAM_UNITS) | frozenset(SETTINGS_BY_NAME)


def _check_setting(spec: Setting, v: object) -> str:
    name = spec.name
    if isinstance(spec.default, str):
        if v not in spec.choices:
            return f"{name} must be one of {', '.join(spec.choices)}, got {v!r}"
        return ""
    if isinstance(spec.default, int):
        if isinstance(v, bool) or not isinstance(v, int) or not spec.lo <= v <= spec.hi:
            return f"{name} must be an integer >= {spec.lo:g} and <= {spec.hi:g}, got {v!r}"
        return ""
    return check_range(name, v, spec.unit, spec.lo, spec.hi)


def validate_settings(
    proposed: Mapping[str, object], current: Mapping[str, object] | None = None
) -> str:
    """Check proposed simulator settings by name; ``current`` holds the values in force.

    Returns a reason a user can act on, or "" when the proposal is acceptable. The crane's
    physical parameters go through :func:`crane_sim.model.validate_params`, the others
    through the ranges of :data:`SETTINGS`; names this function does not know (rclpy's
    ``use_sim_time``, say) are accepted.
    """
    reason = validate_params({k: v for k, v in proposed.items() if k in PARAM_UNITS})
    if reason:
        return reason
    for name, v in proposed.items():
        spec = SETTINGS_BY_NAME.get(name)
        if spec is not None:
            reason = _check_setting(spec, v)
            if reason:
                return reason
    merged = {**(current or {}), **proposed}
    if "disturbance_start" in merged and "disturbance_end" in merged:
        start, end = merged["disturbance_start"], merged["disturbance_end"]
        if end < start:
            return (
                f"disturbance_end ({end:g} s) must be >= disturbance_start ({start:g} s); "
                "set both in one request, or move the end first"
            )
    return ""


class Plant:
    """The simulated crane between two samples.

    Parameters
    ----------
    params : CraneParams
        Physical parameters (validated).
    dt : float
        Step [s], > 0.
    initial : PlantState
        State after construction and after every :meth:`reset`.
    command_timeout : float
        [s]; when the latest valid command is older than this (in plant time), the applied
        force is 0. 0 disables the timeout (the last command is held for ever). Before the
        first command the applied force is 0 and :attr:`timed_out` is True.
    disturbance : PayloadPulse
        Horizontal force on the payload, scheduled on the plant time ``t``.
    kick_size : float
        [rad/s] added to the swing rate by :meth:`kick`.

    Notes
    -----
    Samples come from :meth:`advance`: the first call after construction or a reset yields
    the initial state without stepping (effort 0); every later call steps by ``dt`` with the
    applied force held over the step and returns that force, which is what the sample
    reports as its effort.
    """

    def __init__(
        self,
        params: CraneParams | None = None,
        dt: float = 1e-3,
        initial: PlantState = REST,
        command_timeout: float = 0.05,
        disturbance: PayloadPulse | None = None,
        kick_size: float = 0.1,
    ) -> None:
        if not (isinstance(dt, (int, float)) and math.isfinite(dt) and dt > 0.0):
            raise ValueError(f"dt must be a finite time > 0 s, got {dt!r}")
        reason = validate_settings(
            {
                "command_timeout": command_timeout,
                "kick_theta_dot": kick_size,
                "initial_x": initial.x,
                "initial_x_dot": initial.x_dot,
                "initial_theta": initial.theta,
                "initial_theta_dot": initial.theta_dot,
            }
        )
        if reason:
            raise ValueError(reason)
        self.params = (params or CraneParams()).checked()
        self.dt = float(dt)
        self.initial = PlantState(*(float(v) for v in initial))
        self.command_timeout = float(command_timeout)
        self.disturbance = disturbance or PayloadPulse()
        self.kick_size = float(kick_size)
        self.state = self.initial
        self.steps = 0  # since construction or the last reset
        self.steps_total = 0  # never restarts: the clock of the command timeout
        self.held_force = 0.0  # [N] latest valid command
        self.commands_received = 0
        self.commands_ignored = 0  # non-finite commands, never applied
        self._command_step: int | None = None  # steps_total when the latest command came
        self._fresh = True  # the next sample is the initial state, not a step

    # --- time -----------------------------------------------------------------------------

    @property
    def t(self) -> float:
        """Plant time [s] of the current state, since construction or the last reset."""
        return self.steps * self.dt

    # --- commands -------------------------------------------------------------------------

    def command(self, force: float) -> bool:
        """Hold ``force`` [N] from the next step on. A non-finite force is ignored (counted
        in :attr:`commands_ignored`, the previous command stays held); returns whether it
        was accepted."""
        if not math.isfinite(force):
            self.commands_ignored += 1
            return False
        self.held_force = float(force)
        self.commands_received += 1
        self._command_step = self.steps_total
        return True

    @property
    def command_age(self) -> float | None:
        """Plant time [s] since the latest valid command, None if none came yet."""
        if self._command_step is None:
            return None
        return (self.steps_total - self._command_step) * self.dt

    @property
    def timed_out(self) -> bool:
        """True when the next step applies 0 N because no command is recent enough."""
        age = self.command_age
        if age is None:
            return True
        return self.command_timeout > 0.0 and age > self.command_timeout

    def applied_force(self) -> float:
        """Force [N] the next step applies: the held command, or 0 after a timeout."""
        return 0.0 if self.timed_out else self.held_force

    # --- stepping -------------------------------------------------------------------------

    def advance(self) -> float:
        """Produce the next sample in :attr:`state`; returns its effort [N], the force
        applied during the step that produced it (0 for the initial state)."""
        if self._fresh:
            self._fresh = False
            return 0.0
        force = self.applied_force()
        f_d = self.disturbance(self.steps * self.dt)
        self.state = rk4_step(self.state, force, self.dt, self.params, f_d)
        self.steps += 1
        self.steps_total += 1
        return force

    def stop(self) -> float:
        """Drop the held command (0 N from now on) and produce one last sample, as
        :meth:`advance` does; returns its effort (0)."""
        self.held_force = 0.0
        self._command_step = None
        return self.advance()

    # --- disturbances and resets ----------------------------------------------------------

    def kick(self, delta_theta_dot: float | None = None) -> PlantState:
        """Add ``delta_theta_dot`` [rad/s] (default :attr:`kick_size`) to the swing rate of
        the current state; the next step starts from the kicked state."""
        d = self.kick_size if delta_theta_dot is None else float(delta_theta_dot)
        if not math.isfinite(d):
            raise ValueError(f"a kick must be a finite swing rate [rad/s], got {d!r}")
        self.state = kick(self.state, d)
        return self.state

    def reset(self) -> None:
        """Back to :attr:`initial`; the plant time restarts at 0 and the next sample is the
        initial state. The held command and its age are kept (the controller keeps
        running)."""
        self.state = self.initial
        self.steps = 0
        self._fresh = True

    def disturbance_active(self) -> bool:
        """True when the next step applies a non-zero payload force."""
        return self.disturbance(self.steps * self.dt) != 0.0

    def set_params(self, **changes: float) -> None:
        """Change physical parameters by name (validated; ValueError with the reason)."""
        self.params = replace(self.params, **changes).checked()


class SettleGate:
    """Opens once a condition has held for ``settle_s`` without a break.

    For "both directions are matched" before the first sample: discovery reports a match a
    little before the middleware delivers on it, so a sample sent at once can be lost. A
    break (the match lost again) starts the wait over.
    """

    def __init__(self, settle_s: float) -> None:
        self.settle_s = settle_s
        self._since: float | None = None  # [s] when the condition last began to hold

    def update(self, held: bool, now: float) -> bool:
        """The condition's state at ``now`` [s]; True once it has held for ``settle_s``."""
        if not held:
            self._since = None
            return False
        if self._since is None:
            self._since = now
            return False
        return now - self._since >= self.settle_s


class SampleClock:
    """Stamps of the samples and, in realtime mode, their deadlines (integer ns).

    Sample ``n`` (counted from :meth:`start`) has the stamp
    ``t0_stamp + round(n * 1e9 / rate)`` and the deadline ``t0_mono + round(n * 1e9 / rate)``
    on a monotonic clock, so consecutive stamps are one step apart (to the nanosecond for
    rates that do not divide 1e9) and never drift from ``n * dt``.

    Parameters
    ----------
    rate : float
        Samples per second [Hz], > 0.
    max_catch_up_steps : int
        Realtime: a backlog of more samples than this is not caught up (see :meth:`due`).
    steps_per_tick : int
        Realtime: at most this many samples per call of :meth:`due`.
    """

    def __init__(self, rate: float, max_catch_up_steps: int = 250, steps_per_tick: int = 4):
        if not (isinstance(rate, (int, float)) and math.isfinite(rate) and rate > 0.0):
            raise ValueError(f"rate must be a finite rate > 0 Hz, got {rate!r}")
        self.period_ns = 1e9 / rate
        self.max_catch_up_steps = max(1, int(max_catch_up_steps))
        self.steps_per_tick = max(1, int(steps_per_tick))
        self.n = 0  # samples taken since the time base was (re)set
        self.t0_stamp_ns = 0
        self.t0_mono_ns: int | None = None
        self.overruns = 0
        self.skipped_steps = 0
        self.max_late_ns = 0  # worst lateness seen by due() [ns]; the caller may zero it

    def offset_ns(self, n: int) -> int:
        return round(n * self.period_ns)

    def start(self, mono_ns: int, stamp_ns: int) -> None:
        """Realtime: sample 0 is due at ``mono_ns`` and is stamped ``stamp_ns``."""
        self.t0_mono_ns = int(mono_ns)
        self.t0_stamp_ns = int(stamp_ns)
        self.n = 0

    @property
    def started(self) -> bool:
        return self.t0_mono_ns is not None

    def deadline_ns(self) -> int:
        """Realtime: the monotonic deadline [ns] of the next sample (after :meth:`start`)."""
        return self.t0_mono_ns + self.offset_ns(self.n)

    def take(self) -> int:
        """The stamp [ns] of the next sample; counts it."""
        stamp = self.t0_stamp_ns + self.offset_ns(self.n)
        self.n += 1
        return stamp

    def due(self, mono_ns: int) -> int:
        """Realtime: how many samples to produce now (then :meth:`take` each).

        Every sample whose deadline has passed is due, at most ``steps_per_tick`` per call,
        so a backlog is worked off over several calls. A backlog of more than
        ``max_catch_up_steps`` is dropped instead: one overrun is counted, the skipped
        samples are added to :attr:`skipped_steps`, and the time base restarts at
        ``mono_ns`` with the stamp moved on by the elapsed time (stamps keep tracking the
        clock; they jump by the skipped time). Returns 1 then.
        """
        if self.t0_mono_ns is None:
            raise RuntimeError("SampleClock.due() before start()")
        late = mono_ns - (self.t0_mono_ns + self.offset_ns(self.n))
        if late < 0:
            return 0
        if late > self.max_late_ns:
            self.max_late_ns = late
        backlog = int(late / self.period_ns) + 1
        if backlog > self.max_catch_up_steps:
            self.overruns += 1
            self.skipped_steps += backlog - 1
            self.t0_stamp_ns += self.offset_ns(self.n) + late
            self.t0_mono_ns = int(mono_ns)
            self.n = 0
            return 1
        return min(backlog, self.steps_per_tick)


class LatencyHistogram:
    """Durations in 10 us bins up to 50 ms (beyond: the last bin): percentiles of a long
    run at a fixed memory cost and one integer division per sample."""

    BIN_NS = 10_000
    BINS = 5_000

    def __init__(self) -> None:
        self.hist = [0] * self.BINS
        self.count = 0
        self.max_ns = 0

    def add(self, ns: int) -> None:
        b = ns // self.BIN_NS
        self.hist[(b if b < self.BINS else self.BINS - 1) if b > 0 else 0] += 1
        self.count += 1
        if ns > self.max_ns:
            self.max_ns = ns

    def percentile_us(self, q: float) -> float:
        """Upper edge of the bin holding the q-th percentile [us] (nan when empty)."""
        if not self.count:
            return math.nan
        rank = max(1, math.ceil(q / 100.0 * self.count))
        acc = 0
        for i, n in enumerate(self.hist):
            acc += n
            if acc >= rank:
                return (i + 1) * self.BIN_NS / 1000.0
        return self.BINS * self.BIN_NS / 1000.0


class AnswerTiming:
    """Round trip of the control loop as the plant sees it (for /diagnostics and bench).

    ``published(t, late)`` when a sample goes out, ``answered(t)`` when a force_command
    comes in (monotonic ns). The round trip is publish -> first command after it; a sample
    whose answer has not arrived when the next sample is published is a *missed update*
    (the plant steps on with the previous force). Counting starts at the first answer: the
    samples published before any controller answered (start-up, discovery) are counted
    apart (``samples_before_first_answer``), not as missed updates. ``late`` [ns], when
    given, is how long after its deadline the sample's step began (realtime pacing: the
    timer's jitter). Both go into :class:`LatencyHistogram` bins, so a long run costs no
    memory growth.
    """

    BIN_NS = LatencyHistogram.BIN_NS
    BINS = LatencyHistogram.BINS

    def __init__(self) -> None:
        self.rtt = LatencyHistogram()
        self.lateness = LatencyHistogram()
        self.hist = self.rtt.hist
        self.answers = 0
        self.missed = 0
        self.samples = 0
        self.samples_before_first_answer = 0
        self.judged = 0  # samples published after the first answer (each judges its predecessor)
        self.first_mono_ns: int | None = None  # first sample
        self.last_mono_ns: int | None = None  # latest sample
        self.last_answer_ns = 0  # latest answer (0: none yet)
        self._pending_ns: int | None = None

    def published(self, mono_ns: int, late_ns: int | None = None) -> None:
        if self.answers:
            self.judged += 1
            if self._pending_ns is not None:
                self.missed += 1
        else:
            self.samples_before_first_answer += 1
            if self.first_mono_ns is None:
                self.first_mono_ns = mono_ns
        self._pending_ns = mono_ns
        self.last_mono_ns = mono_ns
        self.samples += 1
        if late_ns is not None:
            self.lateness.add(late_ns)

    @property
    def pending(self) -> bool:
        """The latest sample is not answered yet."""
        return self._pending_ns is not None

    def answered(self, mono_ns: int) -> None:
        t = self._pending_ns
        if t is None or mono_ns < t:
            # a second command for the same sample, one before any sample, or one that
            # arrived before the latest sample went out (the late answer to an earlier one)
            return
        self._pending_ns = None
        self.last_answer_ns = mono_ns
        self.rtt.add(mono_ns - t)
        self.answers += 1

    def percentile_us(self, q: float) -> float:
        """Round trip: upper edge of the bin holding the q-th percentile [us] (nan without
        answers)."""
        return self.rtt.percentile_us(q)

    def rate_hz(self) -> float:
        """Samples per second of wall time, first to latest (nan before two samples)."""
        if self.first_mono_ns is None or self.last_mono_ns == self.first_mono_ns:
            return math.nan
        return (self.samples - 1) * 1e9 / (self.last_mono_ns - self.first_mono_ns)

    def summary(self) -> dict[str, float]:
        late = self.lateness
        return {
            "samples": self.samples,
            "answers": self.answers,
            "samples_before_first_answer": self.samples_before_first_answer,
            "missed_updates": self.missed,
            "missed_pct": 100.0 * self.missed / max(1, self.judged),
            "rtt_p50_us": self.percentile_us(50),
            "rtt_p99_us": self.percentile_us(99),
            "rtt_max_us": self.rtt.max_ns / 1000.0,
            "rate_hz": self.rate_hz(),
            "elapsed_s": (
                (self.last_mono_ns - self.first_mono_ns) * 1e-9
                if self.first_mono_ns is not None
                else 0.0
            ),
            "late_p50_us": late.percentile_us(50),
            "late_p99_us": late.percentile_us(99),
            "late_max_us": late.max_ns / 1000.0,
        }
