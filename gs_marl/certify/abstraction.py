"""The abstraction behind the safety certificate: angular cells of the relative state with a
distance threshold per cell and per number of steps left, and interval successors.

The relative state is red's pose in blue's frame (``kernel.observe``'s red observation):
red's distance ``rho`` and bearing ``theta`` from blue (blue at the origin heading +x) and
red's heading ``phi`` relative to blue's. The rules are invariant under translation and
rotation, so one step of docs/rules.md, "One time step", is, in Cartesian coordinates
``(x, y) = rho (cos theta, sin theta)``, for blue's action ``(u_b, v_b)`` and ANY red turn
``u`` in ``[-R, R]``::

    phi' = phi + u - u_b
    x'   =  cos(u_b) x + sin(u_b) y + v_r cos(phi') - v_b
    y'   = -sin(u_b) x + cos(u_b) y + v_r sin(phi')

Red can fire on blue iff ``x'^2 + y'^2 < range^2`` and ``|wrap(phi' - atan2(-y', -x'))| <
half_angle``; blue on red iff the distance is in range and ``|atan2(y', x')| < half_angle``.

**Claims.** An angular cell ``(i, j)`` is ``theta`` in ``[i, i+1] * 2 pi / n_theta`` and
``phi`` in ``[j, j+1] * 2 pi / n_phi``. For ``k`` steps left the certificate holds a
threshold ``r[k, i, j]`` and an action ``a[k, i, j]``: from every state of the cell at a
distance of at least ``r[k, i, j]``, blue playing ``a[k, i, j]`` now (and the claims of
``k - 1`` steps after) keeps red from firing for ``k`` steps, whatever red turns. Claims are
"upward closed" in distance, so the distance is never cut into cells: a threshold is a real
number, and a chase at constant distance loses no cell width per step.

**The step rule.** A claim is proved on pieces ``[ra, rb]`` of distance: the piece's states
(a polar box) are bounded by their Cartesian hull, rotated by ``-u_b``; ``phi'`` is cut at
the heading cells' edges, and for each piece ``I`` of it the position is bounded by the hull
plus ``v_r * (cos I, sin I)`` minus ``(v_b, 0)``. The piece passes when in every slice red
cannot fire, and blue surely fires (the game ends in blue's win), or the slice's nearest
distance is at least the threshold of ``k - 1`` steps of every cell it touches, or at
least ``range + (k - 1) * closing`` (the distance rule: the distance shrinks by at most
``closing = red_speed + max(blue_speeds)`` a step, so no red can fire sooner). A claim
``[r, infinity)`` is proved by the piece ``[r, e]`` (``e`` the next leaf edge) and the
leaves of a dyadic tree above it (``rho_min + m * leaf``; any block of the tree that passes
covers its leaves), up to ``range + k * closing`` where the distance rule takes over.

Every interval end is widened by ``pad`` (1e-9), far above float64 rounding on numbers below
50 (about 1e-14), so the bounds contain the kernel's own float results; claims are made for
cells and pieces widened by ``pad`` too, so a state that rounding puts on the other side of a
cell edge is covered either way. ``gs_marl.certify.check`` re-verifies the result
independently of this module.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np

from gs_marl.config import EngagementConfig

#: ``action`` of a claim that rests on the distance rule alone (any action keeps it).
DISTANCE = 10
TWO_PI = 2.0 * math.pi


@dataclass(frozen=True)
class Grid:
    """The abstraction's resolution: ``n_theta`` bearings and ``n_phi`` relative headings
    per turn; distance pieces down to ``leaf`` m from ``rho_min`` (a dyadic tree of
    ``2**depth`` leaves); interval ends widened by ``pad``."""

    n_theta: int = 96
    n_phi: int = 96
    rho_min: float = 0.05
    leaf: float = 0.002
    depth: int = 14
    red_split: int = 1
    pad: float = 1e-9

    def __post_init__(self):
        for name in ("rho_min", "leaf", "pad"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) and v > 0):
                raise ValueError(f"grid {name} must be a positive number, got {v!r}")
        for name, low in (("n_theta", 8), ("n_phi", 8), ("depth", 1), ("red_split", 1)):
            v = getattr(self, name)
            if not isinstance(v, (int, np.integer)) or isinstance(v, bool) or v < low:
                raise ValueError(f"grid {name} must be an integer of at least {low}, got {v!r}")

    def top(self) -> float:
        """The distance the dyadic tree reaches."""
        return self.rho_min + self.leaf * 2**self.depth

    def cells(self, rel) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(rho, i, j)`` of relative states ``(N, 3)`` (``x, y, phi``)."""
        rel = np.atleast_2d(np.asarray(rel, np.float64))
        rho = np.hypot(rel[:, 0], rel[:, 1])
        theta = np.arctan2(rel[:, 1], rel[:, 0]) % TWO_PI
        i = np.floor(theta / (TWO_PI / self.n_theta)).astype(np.int64) % self.n_theta
        j = np.floor((rel[:, 2] % TWO_PI) / (TWO_PI / self.n_phi)).astype(np.int64) % self.n_phi
        return rho, i, j


def rule_params(config: EngagementConfig) -> np.ndarray:
    """The rules' numbers the abstraction uses: red's speed and turn limit, the targeting
    range and half-angle, the closing speed and ``max_steps``."""
    if config.ties != "red" or config.red_actions != "turn" or config.observation_noise:
        raise ValueError(
            "the certificate covers the spec's tie rule, red's continuous turn and no noise; "
            f"got ties={config.ties!r}, red_actions={config.red_actions!r}, "
            f"noise={config.observation_noise}"
        )
    return np.array(
        [
            config.red_speed,
            config.red_turn_limit,
            config.targeting_range,
            config.targeting_half_angle,
            config.red_speed + max(config.blue_speeds),
            float(config.max_steps),
        ]
    )


def blue_actions(config: EngagementConfig) -> np.ndarray:
    """``(10, 2)``: each action's turn and speed (docs/rules.md, "Blue's actions")."""
    out = np.empty((10, 2))
    for a in range(10):
        out[a, 0] = (a % 5 - 2) * config.blue_turn_step
        out[a, 1] = config.blue_speeds[a // 5]
    return out


def relative_state(states) -> np.ndarray:
    """Red's pose in blue's frame ``(N, 3)`` (``x, y, phi``) from world states ``(N, 6)``."""
    s = np.atleast_2d(np.asarray(states, np.float64))
    dx = s[:, 3] - s[:, 0]
    dy = s[:, 4] - s[:, 1]
    c = np.cos(s[:, 2])
    sn = np.sin(s[:, 2])
    return np.stack([c * dx + sn * dy, c * dy - sn * dx, (s[:, 5] - s[:, 2]) % TWO_PI], axis=1)


def relative_from_blue_obs(obs) -> np.ndarray:
    """Red's pose in blue's frame from blue's own observation (its pose in red's frame)."""
    o = np.atleast_2d(np.asarray(obs, np.float64))
    h = o[:, 2]  # hb - hr
    c = np.cos(h)
    s = np.sin(h)
    # red relative to blue, in red's frame: (-x, -y); rotate by -(hb - hr) into blue's frame
    x = -(c * o[:, 0] + s * o[:, 1])
    y = -(c * o[:, 1] - s * o[:, 0])
    return np.stack([x, y, (-h) % TWO_PI], axis=1)


# ----------------------------------------------------------------------- interval pieces
@numba.njit(cache=True)
def _cos_range(a, b):
    """min and max of cos over [a, b] (b - a < 2 pi), before widening."""
    ca = math.cos(a)
    cb = math.cos(b)
    lo = min(ca, cb)
    hi = max(ca, cb)
    if math.floor(b / TWO_PI) > math.floor(a / TWO_PI):
        hi = 1.0
    if math.floor((b - math.pi) / TWO_PI) > math.floor((a - math.pi) / TWO_PI):
        lo = -1.0
    return lo, hi


@numba.njit(cache=True)
def _sin_range(a, b):
    return _cos_range(a - 0.5 * math.pi, b - 0.5 * math.pi)


@numba.njit(cache=True)
def _wrap(a):
    return a - TWO_PI * math.floor((a + math.pi) / TWO_PI)


@numba.njit(cache=True)
def _dist_range(x0, x1, y0, y1):
    """Nearest and farthest distance from the origin to the box."""
    nx = 0.0 if x0 <= 0.0 <= x1 else min(abs(x0), abs(x1))
    ny = 0.0 if y0 <= 0.0 <= y1 else min(abs(y0), abs(y1))
    fx = max(abs(x0), abs(x1))
    fy = max(abs(y0), abs(y1))
    return math.sqrt(nx * nx + ny * ny), math.sqrt(fx * fx + fy * fy)


@numba.njit(cache=True)
def _bearing_range(x0, x1, y0, y1):
    """The angles atan2(y, x) of the box's points as ``[c + lo, c + hi]`` around the centre's
    angle ``c``; ``c`` is nan when the box holds the origin."""
    if x0 <= 0.0 <= x1 and y0 <= 0.0 <= y1:
        return math.nan, 0.0, 0.0
    c = math.atan2(0.5 * (y0 + y1), 0.5 * (x0 + x1))
    lo = math.inf
    hi = -math.inf
    for px in (x0, x1):
        for py in (y0, y1):
            d = _wrap(math.atan2(py, px) - c)
            lo = min(lo, d)
            hi = max(hi, d)
    return c, lo, hi


@numba.njit(cache=True)
def red_may_fire(x0, x1, y0, y1, p0, p1, rng, half, pad):
    """Can red, at some position of the box and heading in ``[p0, p1]``, fire on blue at the
    origin? True unless proved impossible."""
    near, _ = _dist_range(x0, x1, y0, y1)
    if near >= rng + pad:
        return False
    c, lo, hi = _bearing_range(-x1, -x0, -y1, -y0)  # red -> blue: the angles of -box
    if math.isnan(c):
        return True
    a = p0 - (c + hi) - pad
    b = p1 - (c + lo) + pad
    if b - a >= TWO_PI - 2.0 * half:
        return True
    a2 = _wrap(a)
    b2 = a2 + (b - a)
    if a2 < half and b2 > -half:
        return True
    return b2 > TWO_PI - half


@numba.njit(cache=True)
def successor_boxes(ra, rb, ta, tb, p0, p1, ub, vb, red_speed, red_limit, dph, split, pad, out):
    """The slices of one step's successors from the polar box ``rho`` in ``[ra, rb]``,
    ``theta`` in ``[ta, tb]``, ``phi`` in ``[p0, p1]`` (widened), under blue's ``(ub, vb)``
    and every red turn in ``[-R, R]``.

    Each row of ``out`` is one slice, in a frame turned by ``beta`` from blue's new frame
    (``beta`` the box's middle bearing after blue's turn, so that the box is tight along
    the line of sight): ``(x0, x1, y0, y1, phi0, phi1, heading cell, beta)``, ``phi`` in
    blue's new frame. ``phi'`` is cut at the heading cells' edges and each piece into
    ``split`` equal parts. Returns the number of rows."""
    beta = 0.5 * (ta + tb) - ub
    w = 0.5 * (tb - ta)
    hx0 = ra * math.cos(w)
    hx1 = rb
    hy = rb * math.sin(w)
    cb = math.cos(beta)
    sb = math.sin(beta)
    q0 = p0 - red_limit - ub - pad
    q1 = p1 + red_limit - ub + pad
    k0 = int(math.floor((q0 - pad) / dph))
    k1 = int(math.floor((q1 + pad) / dph))
    m = 0
    for k in range(k0, k1 + 1):
        a0 = max(q0, k * dph - pad)
        b0 = min(q1, (k + 1) * dph + pad)
        if a0 > b0:
            continue
        step = (b0 - a0) / split
        for q in range(split):
            a = a0 + q * step
            b = b0 if q == split - 1 else a0 + (q + 1) * step
            clo, chi = _cos_range(a - beta, b - beta)
            slo, shi = _sin_range(a - beta, b - beta)
            out[m, 0] = hx0 + red_speed * clo - vb * cb - pad
            out[m, 1] = hx1 + red_speed * chi - vb * cb + pad
            out[m, 2] = -hy + red_speed * slo + vb * sb - pad
            out[m, 3] = hy + red_speed * shi + vb * sb + pad
            out[m, 4] = a
            out[m, 5] = b
            out[m, 6] = k
            out[m, 7] = beta
            m += 1
    return m


@numba.njit(cache=True)
def piece_ok(ra, rb, ta, tb, p0, p1, ub, vb, level, prev, params, split, pad, buf):
    """Does the step rule prove ``level`` steps for the polar box ``rho`` in ``[ra, rb]``,
    ``theta`` in ``[ta, tb]``, ``phi`` in ``[p0, p1]`` (already widened) under blue's
    ``(ub, vb)``, given the thresholds ``prev`` of ``level - 1`` steps?"""
    red_speed, red_limit, rng, half, closing, _ = params
    if ra >= rng + closing * level + pad:
        return True  # the distance rule
    n_theta, n_phi = prev.shape
    dth = TWO_PI / n_theta
    dph = TWO_PI / n_phi
    m = successor_boxes(ra, rb, ta, tb, p0, p1, ub, vb, red_speed, red_limit, dph, split, pad, buf)
    floor_prev = rng + closing * (level - 1) + pad
    for r in range(m):
        bx0, bx1, by0, by1 = buf[r, 0], buf[r, 1], buf[r, 2], buf[r, 3]
        beta = buf[r, 7]
        if red_may_fire(bx0, bx1, by0, by1, buf[r, 4] - beta, buf[r, 5] - beta, rng, half, pad):
            return False
        near, far = _dist_range(bx0, bx1, by0, by1)
        c, lo, hi = _bearing_range(bx0, bx1, by0, by1)
        if math.isnan(c):
            return False
        cb = _wrap(c + beta)
        if far < rng - pad and cb + lo > -half + pad and cb + hi < half - pad:
            continue  # blue surely fires, red surely not: blue's win
        if near >= floor_prev or level == 1:
            continue
        kk = int(buf[r, 6]) % n_phi
        t0 = int(math.floor((c + beta + lo - pad) / dth))
        t1 = int(math.floor((c + beta + hi + pad) / dth))
        for t in range(t0, t1 + 1):
            if prev[t % n_theta, kk] > near:
                return False
    return True


# ------------------------------------------------------------------ the threshold search
@numba.njit(cache=True)
def _cell_ok(ra, rb, i, j, ub, vb, level, prev, params, grid, buf):
    n_theta, n_phi = prev.shape
    pad = grid[4]
    dth = TWO_PI / n_theta
    dph = TWO_PI / n_phi
    return piece_ok(
        ra - pad,
        rb + pad,
        i * dth - pad,
        (i + 1) * dth + pad,
        j * dph - pad,
        (j + 1) * dph + pad,
        ub,
        vb,
        level,
        prev,
        params,
        int(grid[3]),
        pad,
        buf,
    )


@numba.njit(cache=True)
def _threshold(i, j, ub, vb, level, prev, floor_leaf, params, grid, buf, stack):
    """The least distance ``r`` the step rule proves for cell (i, j) and one action: the
    highest failing leaf of the dyadic tree at or above ``floor_leaf``, then bisection of
    the piece below that leaf's top edge."""
    rho_min, leaf, depth = grid[0], grid[1], int(grid[2])
    top_needed = params[2] + params[4] * level + grid[4]
    sp = 0
    stack[0, 0] = depth
    stack[0, 1] = 0
    sp = 1
    fail_leaf = -1
    while sp > 0:
        sp -= 1
        lv = stack[sp, 0]
        mm = stack[sp, 1]
        first = mm << lv
        last = first + (1 << lv)
        if last <= floor_leaf:
            continue
        ra = rho_min + first * leaf
        rb = rho_min + last * leaf
        if ra >= top_needed:
            continue
        if _cell_ok(ra, rb, i, j, ub, vb, level, prev, params, grid, buf):
            continue
        if lv == 0:
            fail_leaf = first
            break
        stack[sp, 0] = lv - 1
        stack[sp, 1] = 2 * mm
        stack[sp + 1, 0] = lv - 1
        stack[sp + 1, 1] = 2 * mm + 1
        sp += 2
    if fail_leaf < 0:
        return rho_min + floor_leaf * leaf
    e = rho_min + (fail_leaf + 1) * leaf
    if e >= top_needed:
        return top_needed
    lo = e - leaf  # fails
    hi = e  # an empty piece: passes
    for _ in range(20):
        mid = 0.5 * (lo + hi)
        if _cell_ok(mid, e, i, j, ub, vb, level, prev, params, grid, buf):
            hi = mid
        else:
            lo = mid
    return hi


@numba.njit(cache=True, parallel=True)
def _level(level, prev, out_r, out_a, order, controls, params, grid):
    n_theta, n_phi = prev.shape
    rho_min, leaf, depth = grid[0], grid[1], int(grid[2])
    top_needed = params[2] + params[4] * level + grid[4]
    for i in numba.prange(n_theta):
        buf = np.empty((256, 8))
        stack = np.empty((2 * depth + 4, 2), np.int64)
        for j in range(n_phi):
            floor_leaf = max(0, int(math.floor((prev[i, j] - rho_min) / leaf)))
            best = top_needed
            best_a = 10
            for q in range(order.shape[0]):
                a = order[q]
                r = _threshold(
                    i, j, controls[a, 0], controls[a, 1], level, prev, floor_leaf, params, grid, buf, stack
                )
                if r < best:
                    best = r
                    best_a = a
                    if best <= rho_min + floor_leaf * leaf:
                        break
            out_r[i, j] = best
            out_a[i, j] = best_a


#: The order actions are tried in (ties go to the first): fast before slow, straight first.
ACTION_ORDER = np.array([7, 6, 8, 5, 9, 2, 1, 3, 0, 4], np.int64)


def grid_params(grid: Grid) -> np.ndarray:
    return np.array([grid.rho_min, grid.leaf, float(grid.depth), float(grid.red_split), grid.pad])


def round_up32(r: np.ndarray) -> np.ndarray:
    """Thresholds as float32, rounded up (a higher threshold claims less: still proved)."""
    r32 = r.astype(np.float32)
    low = r32.astype(np.float64) < r
    r32[low] = np.nextafter(r32[low], np.float32(np.inf))
    return r32


def build(config: EngagementConfig, grid: Grid, progress=None):
    """Thresholds ``(max_steps + 1, n_theta, n_phi)`` (float32, level 0 all zero) and
    actions (uint8, :data:`DISTANCE` where the distance rule alone gives the threshold)."""
    params = rule_params(config)
    controls = blue_actions(config)
    gp = grid_params(grid)
    if grid.top() < config.targeting_range + params[4] * config.max_steps + 1.0:
        raise ValueError(
            f"grid reaches {grid.top():.2f} m: raise depth or leaf so that it covers "
            f"range + max_steps * closing = {config.targeting_range + params[4] * config.max_steps:.2f} m"
        )
    K = config.max_steps
    r = np.zeros((K + 1, grid.n_theta, grid.n_phi), np.float32)
    acts = np.full((K + 1, grid.n_theta, grid.n_phi), DISTANCE, np.uint8)
    for k in range(1, K + 1):
        out_r = np.empty((grid.n_theta, grid.n_phi))
        out_a = np.empty((grid.n_theta, grid.n_phi), np.uint8)
        _level(k, r[k - 1].astype(np.float64), out_r, out_a, ACTION_ORDER, controls, params, gp)
        r[k] = round_up32(out_r)
        acts[k] = out_a
        if progress is not None:
            progress(k, r[k], acts[k])
    return r, acts
