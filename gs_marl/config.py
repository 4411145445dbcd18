"""The engagement's configuration: every parameter of the rules, frozen and validated.

The two presets are the columns of the preset table (docs/rules.md, "Presets"):
``reference`` (the companion code, where the published 80/80 came from) and ``paper`` (the
paper's Table 1). A variant is made by overriding fields::

    cfg = EngagementConfig.preset("reference", red_speed=0.12, max_steps=200)
"""

from __future__ import annotations

import ast
import dataclasses
import difflib
import hashlib
import json
import math
import operator
from dataclasses import dataclass, field
from typing import Any

REWARD_SCHEMES = ("paper", "zero_sum")
#: The tie rules: "red" (the spec's: red wins when both can fire) or "draw" (a tied game).
TIE_RULES = ("red", "draw")
#: Red's action forms: a continuous turn, an index into K evenly spaced turns, or blue's ten
#: actions (docs/rules.md, "Red's action").
RED_ACTION_FORMS = ("turn", "discrete", "blue")
#: The variant fields and their defaults; at its default a field is left out of
#: ``config_hash()``, so configurations made before these fields existed keep their hash.
VARIANT_DEFAULTS: dict[str, Any] = {
    "ties": "red",
    "red_actions": "turn",
    "red_turn_count": 9,
    "obs_noise_position": 0.0,
    "obs_noise_heading": 0.0,
}


@dataclass(frozen=True)
class EngagementConfig:
    """Every parameter of the greedy-shooter engagement (units: metres, radians, steps).

    ``blue_speeds`` is (slow, fast); blue's ten actions are the five turns
    ``(-2, -1, 0, +1, +2) * blue_turn_step`` at each speed. ``targeting_half_angle`` is half the
    sector's central angle. ``reward_scheme`` is ``"paper"`` (1 to the winner, 0 otherwise)
    or ``"zero_sum"`` (+1 / -1, 0 on a draw). ``start_std`` is the spread of blue's training
    start around red (the paper's N(0, 0.5^2)); ``max_start_separation`` bounds any start,
    which gives the observation spaces finite declared bounds.

    The variant fields: ``ties`` (``"red"``, the spec's rule, or ``"draw"``: both able to fire
    ends the game tied, ``Outcome.TIE``); ``red_actions`` (``"turn"``: a continuous turn in
    [-R, R]; ``"discrete"``: an index k in 0..K-1 meaning the turn ``linspace(-R, R, K)[k]``,
    K = ``red_turn_count``; ``"blue"``: blue's ten actions); ``obs_noise_position`` (m) and
    ``obs_noise_heading`` (rad), the standard deviations of Gaussian noise on what each side
    observes. Every field, its value in each preset and its validation: docs/rules.md,
    "Presets".
    """

    blue_speeds: tuple[float, float] = (0.05, 0.1)
    blue_turn_step: float = math.pi / 24
    red_speed: float = 0.1
    red_turn_limit: float = math.pi / 12
    targeting_range: float = 0.25
    targeting_half_angle: float = math.pi / 24
    max_steps: int = 100
    reward_scheme: str = "paper"
    start_std: float = 0.5
    max_start_separation: float = 5.0
    ties: str = "red"
    red_actions: str = "turn"
    red_turn_count: int = 9
    obs_noise_position: float = 0.0
    obs_noise_heading: float = 0.0
    name: str = field(default="custom", compare=False)

    def __post_init__(self) -> None:
        speeds = self.blue_speeds
        if isinstance(speeds, (str, bytes)) or not hasattr(speeds, "__len__") or len(speeds) != 2:
            raise ValueError(f"blue_speeds must be a pair (slow, fast), got {speeds!r}")
        speeds = tuple(_real("blue_speeds", s) for s in speeds)
        for s in speeds:
            if not s > 0:
                raise ValueError(f"blue_speeds must be positive, got {self.blue_speeds!r}")
        object.__setattr__(self, "blue_speeds", speeds)
        for name in (
            "blue_turn_step",
            "red_speed",
            "red_turn_limit",
            "targeting_range",
            "start_std",
            "max_start_separation",
        ):
            value = _real(name, getattr(self, name))
            if name in ("blue_turn_step", "red_turn_limit", "start_std"):
                ok = value >= 0
            else:
                ok = value > 0
            if not ok:
                raise ValueError(
                    f"{name} must be {'non-negative' if name in ('blue_turn_step', 'red_turn_limit', 'start_std') else 'positive'}, got {value!r}"
                )
            if name in ("blue_turn_step", "red_turn_limit") and value > math.pi:
                raise ValueError(f"{name} must be at most pi, got {value!r}")
            object.__setattr__(self, name, value)
        half = _real("targeting_half_angle", self.targeting_half_angle)
        if not 0 < half <= math.pi:
            raise ValueError(f"targeting_half_angle must be in (0, pi], got {half!r}")
        object.__setattr__(self, "targeting_half_angle", half)
        steps = self.max_steps
        if isinstance(steps, bool) or not isinstance(steps, (int,)) and not (hasattr(steps, "__index__")):
            raise ValueError(f"max_steps must be a positive integer, got {steps!r}")
        steps = int(steps)
        if steps <= 0:
            raise ValueError(f"max_steps must be a positive integer, got {steps!r}")
        object.__setattr__(self, "max_steps", steps)
        if self.reward_scheme not in REWARD_SCHEMES:
            raise ValueError(f"reward_scheme must be one of {REWARD_SCHEMES}, got {self.reward_scheme!r}")
        self._check_variant_fields()

    def _check_variant_fields(self) -> None:
        if not isinstance(self.ties, str) or self.ties not in TIE_RULES:
            raise ValueError(f"ties must be one of {TIE_RULES}, got {self.ties!r}")
        object.__setattr__(self, "ties", str(self.ties))
        form = self.red_actions
        if not isinstance(form, str) or form not in RED_ACTION_FORMS:
            raise ValueError(f"red_actions must be one of {RED_ACTION_FORMS}, got {form!r}")
        form = str(form)
        object.__setattr__(self, "red_actions", form)
        count = self.red_turn_count
        if isinstance(count, bool) or not hasattr(count, "__index__"):
            raise ValueError(f"red_turn_count must be an integer >= 2, got {count!r}")
        count = int(count)
        if count < 2:
            raise ValueError(f"red_turn_count must be an integer >= 2, got {count!r}")
        if form != "discrete" and count != VARIANT_DEFAULTS["red_turn_count"]:
            raise ValueError(
                f"red_turn_count={count!r} has no effect unless "
                f"red_actions='discrete' (red_actions is {form!r})"
            )
        object.__setattr__(self, "red_turn_count", count)
        if form == "blue":
            # red flies blue's action set: its speed and turn limit are blue's, so that the
            # observation bounds and the greedy shooter's pursuit limit stay those of the set
            fast, widest = max(self.blue_speeds), 2 * self.blue_turn_step
            if self.red_speed != fast:
                raise ValueError(
                    f"red_speed must equal max(blue_speeds) = {fast!r} under "
                    f"red_actions='blue', got {self.red_speed!r}"
                )
            if self.red_turn_limit != widest:
                raise ValueError(
                    f"red_turn_limit must equal 2 * blue_turn_step = {widest!r} "
                    f"under red_actions='blue', got {self.red_turn_limit!r}"
                )
        for name in ("obs_noise_position", "obs_noise_heading"):
            value = _real(name, getattr(self, name))
            if value < 0:
                raise ValueError(f"{name} must be non-negative, got {value!r}")
            object.__setattr__(self, name, value)

    # ------------------------------------------------------------------ presets
    @classmethod
    def preset(cls, name: str | EngagementConfig = "reference", **overrides: Any) -> EngagementConfig:
        """The named preset with any field overridden by keyword."""
        if isinstance(name, EngagementConfig):
            base = name
        else:
            if name not in PRESETS:
                raise ValueError(f"preset must be one of {sorted(PRESETS)}, got {name!r}")
            base = PRESETS[name]
        if not overrides:
            return base
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(overrides) - known)
        if unknown:
            raise ValueError(f"unknown configuration field {unknown[0]!r} (fields: {sorted(known)})")
        if "name" not in overrides:
            overrides["name"] = f"{base.name}+" + ",".join(sorted(overrides))
        return dataclasses.replace(base, **overrides)

    # ------------------------------------------------------------------ derived
    @property
    def blue_turns(self) -> tuple[float, ...]:
        """The five turns of blue's actions, in action order (a % 5)."""
        return tuple(k * self.blue_turn_step for k in (-2, -1, 0, 1, 2))

    @property
    def red_action_count(self) -> int | None:
        """How many actions red has: ``red_turn_count`` ("discrete"), 10 ("blue"), or None
        for the continuous turn."""
        return {"turn": None, "discrete": self.red_turn_count, "blue": 10}[self.red_actions]

    @property
    def observation_noise(self) -> bool:
        """Whether the observations carry noise (docs/rules.md, "Observations")."""
        return self.obs_noise_position > 0 or self.obs_noise_heading > 0

    @property
    def position_bound(self) -> float:
        """The largest absolute coordinate of any relative position: the observations' bound."""
        return self.max_start_separation + self.max_steps * (max(self.blue_speeds) + self.red_speed)

    def to_dict(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        d["blue_speeds"] = list(self.blue_speeds)
        return d

    def config_hash(self) -> str:
        """Hash of the rules' parameters (the name is not part of it, nor a variant field at
        its default: :data:`VARIANT_DEFAULTS`)."""
        d = self.to_dict()
        d.pop("name")
        for key, default in VARIANT_DEFAULTS.items():
            if d[key] == default:  # the fields are coerced to the defaults' types
                d.pop(key)
        blob = json.dumps(d, sort_keys=True, default=repr).encode()
        return hashlib.sha256(blob).hexdigest()[:16]


def _real(name: str, value: Any) -> float:
    if isinstance(value, bool):
        raise ValueError(f"{name} must be a real number, got {value!r}")
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a real number, got {value!r}") from None
    if not math.isfinite(x):
        raise ValueError(f"{name} must be finite, got {value!r}")
    return x


PRESETS: dict[str, EngagementConfig] = {
    "reference": EngagementConfig(name="reference"),
    "paper": EngagementConfig(
        blue_turn_step=math.pi / 12,
        red_turn_limit=math.pi / 6,
        targeting_half_angle=math.pi / 12,
        name="paper",
    ),
}


def make_config(preset: str | EngagementConfig = "reference", **overrides: Any) -> EngagementConfig:
    """What every env factory calls: ``preset=`` plus any field as a keyword override."""
    return EngagementConfig.preset(preset, **overrides)


# --------------------------------------------------------------------------- the --set grammar
_OPERATORS = {
    ast.Add: operator.add,
    ast.Sub: operator.sub,
    ast.Mult: operator.mul,
    ast.Div: operator.truediv,
    ast.USub: operator.neg,
    ast.UAdd: operator.pos,
}


def parse_value(text: str):
    """A ``--set`` value: a Python literal (number, tuple, string), with ``pi`` and
    arithmetic allowed (``pi/8``, ``(0.05, 0.1)``); a bare word is a string."""
    try:
        tree = ast.parse(text.strip(), mode="eval").body
    except SyntaxError:
        return text
    if isinstance(tree, ast.Name) and tree.id != "pi":
        return text

    def value(node):
        if isinstance(node, ast.Constant):
            return node.value
        if isinstance(node, ast.Name) and node.id == "pi":
            return math.pi
        if isinstance(node, ast.Tuple | ast.List):
            return tuple(value(e) for e in node.elts)
        if isinstance(node, ast.UnaryOp) and type(node.op) in _OPERATORS:
            return _OPERATORS[type(node.op)](value(node.operand))
        if isinstance(node, ast.BinOp) and type(node.op) in _OPERATORS:
            return _OPERATORS[type(node.op)](value(node.left), value(node.right))
        raise ValueError(f"--set: cannot read {text!r} (a number, a tuple, a string or pi)")

    return value(tree)


def parse_assignments(items, fields: Any = None) -> dict:
    """``["red_speed=0.12", ...]`` as a dict of field -> value: the one ``--set FIELD=VALUE``
    grammar, for a configuration's fields and for a trainer's settings alike.

    Each FIELD may be given once. Without ``fields`` (the configuration: it checks the names
    and values itself) each VALUE is :func:`parse_value`'s literal and ``name`` is refused.
    With ``fields`` (a dataclass, or a mapping of each field to its default) FIELD must be
    one of them and VALUE is read by its default's type: a bool takes true/false (yes/no,
    1/0), an int an integer (``1e3`` too), a float a number (``pi`` and arithmetic too), a
    tuple comma-separated items of its first item's type (``64,32``), a str the text as it
    is. A ValueError names the item, the field and the value.
    """
    defaults = None if fields is None else _field_defaults(fields)
    out = {}
    for item in items:
        name, sep, text = item.partition("=")
        if not sep or not name.strip():
            raise ValueError(f"--set takes FIELD=VALUE, got {item!r}")
        name = name.strip()
        if name in out:
            raise ValueError(f"--set {name} given twice")
        if defaults is None:
            if name == "name":
                raise ValueError("--set name: the configuration's name is not a rule; set a field")
            out[name] = parse_value(text)
            continue
        if name not in defaults:
            near = difflib.get_close_matches(name, list(defaults), n=1, cutoff=0.6)
            raise ValueError(
                f"--set {item!r}: expected FIELD=VALUE with FIELD one of {sorted(defaults)}"
                + (f" (did you mean {near[0]}?)" if near else "")
            )
        out[name] = _typed_value(item, name, text, defaults[name])
    return out


_TRUE, _FALSE = ("1", "true", "yes"), ("0", "false", "no")


def _field_defaults(fields: Any) -> dict:
    """Field name -> default (``dataclasses.MISSING`` where it has none) of a dataclass or a mapping."""
    if dataclasses.is_dataclass(fields):
        out = {}
        for f in dataclasses.fields(fields):
            if f.default is not dataclasses.MISSING:
                out[f.name] = f.default
            elif f.default_factory is not dataclasses.MISSING:
                out[f.name] = f.default_factory()
            else:
                out[f.name] = dataclasses.MISSING
        return out
    return dict(fields)


def _typed_value(item: str, name: str, text: str, default: Any) -> Any:
    """``text`` read as a value of ``default``'s type (see :func:`parse_assignments`)."""
    if isinstance(default, bool):
        if text.strip().lower() not in _TRUE + _FALSE:
            raise ValueError(f"--set {item!r}: {name} is a bool, expected true or false, got {text!r}")
        return text.strip().lower() in _TRUE
    if isinstance(default, str):
        return text
    if isinstance(default, tuple):
        kind = type(default[0]) if default else int
        parts = [p for p in text.strip().strip("()[]").split(",") if p.strip()]
        return tuple(_scalar(item, name, p, kind) for p in parts)
    if isinstance(default, int | float):
        return _scalar(item, name, text, type(default))
    return parse_value(text)  # no default, or one of another type: the literal


def _scalar(item: str, name: str, text: str, kind: type) -> Any:
    """An int or a float (or, for another ``kind``, ``kind(text)``) from ``text``."""
    if kind not in (int, float):
        try:
            return kind(text.strip())
        except (TypeError, ValueError):
            raise ValueError(f"--set {item!r}: {name} takes a {kind.__name__}, got {text!r}") from None
    try:
        return kind(text.strip())
    except ValueError:
        pass
    noun = "an integer" if kind is int else "a number"
    try:
        value = parse_value(text)
    except (ValueError, ZeroDivisionError, TypeError):
        value = None
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ValueError(f"--set {item!r}: {name} is {noun}, got {text!r}")
    if kind is int:
        if not (math.isfinite(value) and value == int(value)):
            raise ValueError(f"--set {item!r}: {name} is {noun}, got {text!r}")
        return int(value)
    return float(value)


def split_preset(text: str) -> tuple[str, dict]:
    """``"reference:red_speed=0.12,max_steps=50"`` as ``("reference", {...})``: a preset with
    field overrides (the same as ``--preset reference --set red_speed=0.12 ...``)."""
    name, _, rest = text.partition(":")
    items, depth, current = [], 0, ""
    for ch in rest:
        depth += ch in "([" and 1 or (ch in ")]" and -1 or 0)
        if ch == "," and depth == 0:
            items.append(current)
            current = ""
        else:
            current += ch
    if current.strip():
        items.append(current)
    return name.strip(), parse_assignments(items)
