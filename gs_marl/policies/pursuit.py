"""Classical guidance laws as batched scripted policies: reference points for the board.

Every law reads the side's paper-form observation ``obs[N, 3] = (x, y, h)``: one's own pose
in the opponent's frame, so the opponent sits at the origin heading along +x at its speed
``v_t``, and one's own heading relative to it is ``h``. Notation used in the docstrings:

* ``r = hypot(x, y)``, the separation;
* ``beta(px, py) = wrap(atan2(py - y, px - x) - h)``, the bearing of the point ``(px, py)``
  (opponent's frame) off one's own nose, ``wrap`` mapping onto [-pi, pi);
* ``pursuit(px, py, L) = clip(beta(px, py), -L, +L)``, computed by
  :func:`gs_marl.kernel.pursuit_turn` on the observation shifted so ``(px, py)`` is the origin;
* ``snap(turn)``: blue's action for a turn, ``round(turn / blue_turn_step)`` clipped to
  -2..+2 (numpy's round-half-to-even on ties), at the law's speed: index ``k + 2`` slow,
  ``k + 7`` fast. Blue's turn limit is ``L = 2 * blue_turn_step``.

Laws aiming at a predicted point assume the opponent flies straight on at its speed: that
is the classical textbook model, not red's real (turning) motion, and it is why lead pursuit
is a reference point rather than a solution. All laws are stateless and deterministic.
"""

from __future__ import annotations

import math

import numpy as np

from gs_marl import kernel
from gs_marl.config import EngagementConfig
from gs_marl.policies.scripted import GreedyShooter, _config

SPEEDS = ("slow", "fast")


def intercept_time(obs: np.ndarray, target_speed: float, own_speed: float, horizon: float) -> np.ndarray:
    """Steps ``tau`` until one can meet an opponent flying straight on, per game.

    The smallest ``tau >= 0`` with ``|(v_t * tau, 0) - (x, y)| = v_o * tau``, i.e. a root of
    ``(v_t^2 - v_o^2) tau^2 - 2 v_t x tau + r^2 = 0``; where no such root exists (a slower or
    equally fast chaser behind the target) ``tau = r / v_o``. Either way clipped to
    ``[0, horizon]``.
    """
    o = np.asarray(obs, dtype=np.float64).reshape(-1, 3)
    x, y = o[:, 0], o[:, 1]
    r2 = x * x + y * y
    a = target_speed**2 - own_speed**2
    b = -2.0 * target_speed * x
    fallback = np.sqrt(r2) / own_speed
    if abs(a) < 1e-12:
        with np.errstate(divide="ignore", invalid="ignore"):
            tau = np.where(b < 0, r2 / -b, np.inf)
    else:
        disc = b * b - 4.0 * a * r2
        root = np.sqrt(np.maximum(disc, 0.0))
        t1 = (-b - root) / (2.0 * a)
        t2 = (-b + root) / (2.0 * a)
        t1 = np.where(t1 >= 0, t1, np.inf)
        t2 = np.where(t2 >= 0, t2, np.inf)
        tau = np.where(disc >= 0, np.minimum(t1, t2), np.inf)
    tau = np.where(np.isfinite(tau), tau, fallback)
    return np.clip(tau, 0.0, horizon)


def aim_at(obs: np.ndarray, px, py=0.0) -> np.ndarray:
    """The observation re-expressed relative to the point ``(px, py)`` of the opponent's frame.

    The axes are unchanged, so :func:`gs_marl.kernel.pursuit_turn` of the result is the
    pursuit turn toward that point.
    """
    o = np.array(obs, dtype=np.float64).reshape(-1, 3)
    o[:, 0] -= px
    o[:, 1] -= py
    return o


def snap_to_actions(turn: np.ndarray, config: EngagementConfig, fast) -> np.ndarray:
    """Blue's action index for a desired turn and speed: ``snap(turn)`` of the module doc.

    ``fast`` is a bool or a bool array (N,): True picks the fast half (actions 5-9).
    """
    step = config.blue_turn_step
    k = np.round(np.asarray(turn, np.float64) / step) if step > 0 else 0.0 * np.asarray(turn)
    index = np.clip(k, -2, 2).astype(np.int64) + 2
    return index + 5 * np.asarray(fast, dtype=np.int64)


def _speed(speed: str) -> str:
    if speed not in SPEEDS:
        raise ValueError(f"speed must be 'slow' or 'fast', got {speed!r}")
    return speed


class _BluePolicy:
    side = "blue"

    def __init__(self, config, preset, overrides, speed="fast") -> None:
        self.config = _config(config, preset, overrides)
        self.speed = _speed(speed)

    @property
    def own_speed(self) -> float:
        return self.config.blue_speeds[SPEEDS.index(self.speed)]

    @property
    def turn_limit(self) -> float:
        return 2 * self.config.blue_turn_step

    def reset(self) -> None:
        pass

    def _obs(self, obs) -> np.ndarray:
        return np.ascontiguousarray(obs, dtype=np.float64).reshape(-1, 3)

    def __repr__(self) -> str:
        return f"{type(self).__name__}(speed={self.speed!r}, config={self.config.name!r})"


class PurePursuit(_BluePolicy):
    """Pure pursuit for blue: point the nose at red.

    ``action = snap(pursuit(0, 0, L))`` at a fixed speed (``"fast"`` or ``"slow"``). The same
    law as :class:`~gs_marl.policies.GreedyShooter` with ``side="blue"``.
    """

    def __init__(
        self,
        speed: str = "fast",
        config: EngagementConfig | None = None,
        preset: str = "reference",
        **overrides,
    ) -> None:
        super().__init__(config, preset, overrides, speed)

    def act(self, obs: np.ndarray) -> np.ndarray:
        turn = kernel.pursuit_turn(self._obs(obs), self.turn_limit)
        return snap_to_actions(turn, self.config, self.speed == "fast")


class LeadPursuit(_BluePolicy):
    """Lead pursuit for blue: point the nose at where red will be when blue gets there.

    ``tau = intercept_time(obs, v_red, v_blue, horizon)`` (red assumed to fly straight on),
    then ``action = snap(pursuit(v_red * tau, 0, L))`` at a fixed speed.
    """

    def __init__(
        self,
        speed: str = "fast",
        horizon: float = 10.0,
        config: EngagementConfig | None = None,
        preset: str = "reference",
        **overrides,
    ) -> None:
        super().__init__(config, preset, overrides, speed)
        if not horizon >= 0:
            raise ValueError(f"horizon must be non-negative, got {horizon!r}")
        self.horizon = float(horizon)

    def act(self, obs: np.ndarray) -> np.ndarray:
        o = self._obs(obs)
        v_red = self.config.red_speed
        tau = intercept_time(o, v_red, self.own_speed, self.horizon)
        turn = kernel.pursuit_turn(aim_at(o, v_red * tau), self.turn_limit)
        return snap_to_actions(turn, self.config, self.speed == "fast")


class LagPursuit(_BluePolicy):
    """Lag pursuit for blue: point the nose at a point trailing red along its track.

    ``action = snap(pursuit(-v_red * lag_steps, 0, L))``: the aim point is where red was
    ``lag_steps`` steps ago had it flown straight. Aiming behind a turning target keeps the
    chaser outside its turn, trading closure for angle.
    """

    def __init__(
        self,
        speed: str = "fast",
        lag_steps: float = 3.0,
        config: EngagementConfig | None = None,
        preset: str = "reference",
        **overrides,
    ) -> None:
        super().__init__(config, preset, overrides, speed)
        if not lag_steps >= 0:
            raise ValueError(f"lag_steps must be non-negative, got {lag_steps!r}")
        self.lag_steps = float(lag_steps)

    def act(self, obs: np.ndarray) -> np.ndarray:
        o = self._obs(obs)
        turn = kernel.pursuit_turn(aim_at(o, -self.config.red_speed * self.lag_steps), self.turn_limit)
        return snap_to_actions(turn, self.config, self.speed == "fast")


class ProportionalNavigation(_BluePolicy):
    """Proportional navigation for blue: turn at ``gain`` times the line-of-sight rate.

    With ``d = (-x, -y)`` the vector from blue to red and ``w = (v_red - v_b cos h,
    -v_b sin h)`` red's velocity relative to blue (both in red's frame, in metres per step),
    the line of sight turns at ``lambda_dot = (d_x w_y - d_y w_x) / r^2`` radians per step
    (a cross product, the same in every frame). The law is
    ``action = snap(clip(gain * lambda_dot, -L, L))``; when red is more than
    ``pursuit_beyond`` radians off the nose (``|beta(0, 0)| > pursuit_beyond``), where PN
    alone never brings the nose round, it falls back to pure pursuit ``snap(pursuit(0, 0, L))``.
    """

    def __init__(
        self,
        gain: float = 3.0,
        speed: str = "fast",
        pursuit_beyond: float = math.pi / 2,
        config: EngagementConfig | None = None,
        preset: str = "reference",
        **overrides,
    ) -> None:
        super().__init__(config, preset, overrides, speed)
        self.gain = float(gain)
        self.pursuit_beyond = float(pursuit_beyond)

    def line_of_sight_rate(self, obs: np.ndarray) -> np.ndarray:
        o = self._obs(obs)
        x, y, h = o[:, 0], o[:, 1], o[:, 2]
        vb = self.own_speed
        wx = self.config.red_speed - vb * np.cos(h)
        wy = -vb * np.sin(h)
        r2 = np.maximum(x * x + y * y, 1e-12)
        return ((-x) * wy - (-y) * wx) / r2

    def act(self, obs: np.ndarray) -> np.ndarray:
        o = self._obs(obs)
        limit = self.turn_limit
        pn = np.clip(self.gain * self.line_of_sight_rate(o), -limit, limit)
        bearing = kernel.pursuit_turn(o, math.pi)
        pursuit = np.clip(bearing, -limit, limit)
        turn = np.where(np.abs(bearing) > self.pursuit_beyond, pursuit, pn)
        return snap_to_actions(turn, self.config, self.speed == "fast")

    def __repr__(self) -> str:
        return (
            f"ProportionalNavigation(gain={self.gain!r}, speed={self.speed!r}, config={self.config.name!r})"
        )


class BrakeAndTurn(_BluePolicy):
    """Slow-speed lead pursuit that only speeds up to close from behind red.

    Blue at slow speed turns on half the radius of fast flight (reference preset: 0.19 m
    against red's 0.38 m), so a blue that brakes while red comes round at it gets inside
    red's circle, and red, flying twice as fast, overshoots into blue's sector: the tactic
    the paper's learner is seen to use. Blue aims at red's straight-line intercept point at
    slow speed, and brakes except when it sits behind red, nearly lined up on the aim point::

        tau    = intercept_time(obs, v_red, v_slow, horizon)
        beta   = beta(v_red * tau, 0)              # aim point's bearing off blue's nose
        aspect = |atan2(y, x)|                     # blue's angle off red's nose
        slow   if |beta| > brake_angle  or  aspect < front_angle
        fast   otherwise
        action = snap(clip(beta, -L, L)) at that speed

    Defaults (``brake_angle = pi/6``, ``front_angle = pi/2``, ``horizon = 10``) were picked by
    a grid search on ``suites.fair(1000, 123)`` under the reference preset, not on the
    canonical suite.
    """

    def __init__(
        self,
        brake_angle: float = math.pi / 6,
        front_angle: float = math.pi / 2,
        horizon: float = 10.0,
        config: EngagementConfig | None = None,
        preset: str = "reference",
        **overrides,
    ) -> None:
        super().__init__(config, preset, overrides, "slow")
        self.brake_angle = float(brake_angle)
        self.front_angle = float(front_angle)
        self.horizon = float(horizon)

    def act(self, obs: np.ndarray) -> np.ndarray:
        o = self._obs(obs)
        v_red = self.config.red_speed
        tau = intercept_time(o, v_red, self.config.blue_speeds[0], self.horizon)
        bearing = kernel.pursuit_turn(aim_at(o, v_red * tau), math.pi)
        turn = np.clip(bearing, -self.turn_limit, self.turn_limit)
        aspect = np.abs(np.arctan2(o[:, 1], o[:, 0]))
        slow = (np.abs(bearing) > self.brake_angle) | (aspect < self.front_angle)
        return snap_to_actions(turn, self.config, ~slow)

    def __repr__(self) -> str:
        return (
            f"BrakeAndTurn(brake_angle={self.brake_angle!r}, front_angle={self.front_angle!r},"
            f" horizon={self.horizon!r}, config={self.config.name!r})"
        )


class LeadPursuitRed:
    """Lead pursuit for red: an alternative opponent to the greedy shooter.

    Red's observation is red's pose in blue's frame, so blue is at the origin heading +x at
    an assumed speed ``v_b`` (``blue_speed``, blue's fast speed by default). With
    ``tau = intercept_time(obs, v_b, v_red, horizon)`` the turn is
    ``clip(beta(v_b * tau, 0), -R, +R)``, float64, R being red's turn limit. With
    ``horizon = 0`` it is the greedy shooter.
    """

    side = "red"

    def __init__(
        self,
        horizon: float = 10.0,
        blue_speed: float | None = None,
        config: EngagementConfig | None = None,
        preset: str = "reference",
        **overrides,
    ) -> None:
        self.config = _config(config, preset, overrides)
        if not horizon >= 0:
            raise ValueError(f"horizon must be non-negative, got {horizon!r}")
        self.horizon = float(horizon)
        self.blue_speed = float(max(self.config.blue_speeds) if blue_speed is None else blue_speed)

    def act(self, obs: np.ndarray) -> np.ndarray:
        o = np.ascontiguousarray(obs, dtype=np.float64).reshape(-1, 3)
        tau = intercept_time(o, self.blue_speed, self.config.red_speed, self.horizon)
        return kernel.pursuit_turn(aim_at(o, self.blue_speed * tau), self.config.red_turn_limit)

    def reset(self) -> None:
        pass

    def __repr__(self) -> str:
        return (
            f"LeadPursuitRed(horizon={self.horizon!r}, blue_speed={self.blue_speed!r},"
            f" config={self.config.name!r})"
        )


#: The scripted reds, by the name a track or a crossplay table gives them.
SCRIPTED_REDS = ("greedy", "lead-pursuit")


def scripted_red(name: str, config: EngagementConfig):
    """The scripted red called ``name`` (one of :data:`SCRIPTED_REDS`) under ``config``."""
    if name == "greedy":
        return GreedyShooter("red", config=config)
    if name == "lead-pursuit":
        return LeadPursuitRed(config=config)
    raise ValueError(f"unknown scripted red {name!r} (known: {', '.join(SCRIPTED_REDS)})")
