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
from dataclasses import replace

from crane_sim.model import (
    PARAM_UNITS,
    REST,
    CraneParams,
    PayloadPulse,
    PlantState,
    kick,
    rk4_step,
)
from crane_sim.settings import crane_params, disturbance, initial_state, validate_settings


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

    @classmethod
    def from_settings(cls, values: Mapping[str, object]) -> Plant:
        """The plant that a complete set of the ``crane_sim`` node's parameter values
        (:mod:`crane_sim.settings`) describes; ValueError with the reason if invalid."""
        return cls(
            crane_params(values),
            1.0 / float(values["rate"]),
            initial_state(values),
            float(values["command_timeout"]),
            disturbance(values),
            float(values["kick_theta_dot"]),
        )

    def apply_settings(self, changed: Mapping[str, object], values: Mapping[str, object]) -> None:
        """Take accepted live parameter changes ``changed``; ``values`` holds every value in
        force, the changes included. A new initial state applies from the next reset."""
        crane = {k: float(v) for k, v in changed.items() if k in PARAM_UNITS}
        if crane:
            self.set_params(**crane)
        if any(k.startswith("initial_") for k in changed):
            self.initial = initial_state(values)
        if any(k.startswith("disturbance_") for k in changed):
            self.disturbance = disturbance(values)
        if "command_timeout" in changed:
            self.command_timeout = float(changed["command_timeout"])
        if "kick_theta_dot" in changed:
            self.kick_size = float(changed["kick_theta_dot"])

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
