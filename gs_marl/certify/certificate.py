"""The safety certificate as data: what it claims, for which rules, and how it is stored.

A certificate is one ``.npz`` file holding ``thresholds`` (float32, ``(max_steps + 1,
n_theta, n_phi)``), ``actions`` (uint8, same shape; 10 = the distance rule) and ``meta``,
a JSON string: the format, the configuration it is for (preset name, ``config_hash()`` and
the rule numbers the proof uses), the grid (``n_theta``, ``n_phi``, ``rho_min``, ``leaf``,
``depth``, ``red_split``, ``pad``), how it was made, and the SHA-256 of both arrays, so that
a truncated or edited file is refused before anything is checked. The claims the arrays
make are stated in :mod:`gs_marl.certify.abstraction`; :mod:`gs_marl.certify.check`
re-verifies them.
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import tempfile
import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from gs_marl.config import EngagementConfig

FORMAT = "gs-marl-safety-certificate/1"
GRID_FIELDS = ("n_theta", "n_phi", "rho_min", "leaf", "depth", "red_split", "pad")


class CertificateError(ValueError):
    """A certificate file that cannot be used: unreadable, edited, or for other rules."""


def rule_numbers(config: EngagementConfig) -> dict:
    """The configuration's numbers a certificate's proof rests on."""
    return {
        "blue_speeds": list(config.blue_speeds),
        "blue_turn_step": config.blue_turn_step,
        "red_speed": config.red_speed,
        "red_turn_limit": config.red_turn_limit,
        "targeting_range": config.targeting_range,
        "targeting_half_angle": config.targeting_half_angle,
        "max_steps": config.max_steps,
        "ties": config.ties,
        "red_actions": config.red_actions,
    }


def _digest(a: np.ndarray) -> str:
    return hashlib.sha256(np.ascontiguousarray(a).tobytes()).hexdigest()


@dataclass(frozen=True)
class Certificate:
    thresholds: np.ndarray
    actions: np.ndarray
    meta: dict

    @property
    def grid(self) -> dict:
        return self.meta["grid"]

    @property
    def config_hash(self) -> str:
        return self.meta["config_hash"]

    @property
    def digest(self) -> str:
        """A short content hash: what a game-value row names as the certificate it rests on."""
        return hashlib.sha256(
            (self.meta["thresholds_sha256"] + self.meta["actions_sha256"]).encode()
        ).hexdigest()[:16]

    def for_config(self, config: EngagementConfig) -> None:
        """Raise :class:`CertificateError` unless this certificate is for ``config``'s rules."""
        if self.meta["config_hash"] != config.config_hash():
            raise CertificateError(
                f"certificate is for config_hash {self.meta['config_hash']} "
                f"(preset {self.meta['preset']!r}), not {config.config_hash()} ({config.name!r})"
            )
        if self.meta["rules"] != rule_numbers(config):
            raise CertificateError("certificate's rule numbers differ from the configuration's")


def make(thresholds, actions, config: EngagementConfig, grid: dict, made_by: str) -> Certificate:
    thresholds = np.ascontiguousarray(thresholds, np.float32)
    actions = np.ascontiguousarray(actions, np.uint8)
    meta = {
        "format": FORMAT,
        "preset": config.name,
        "config_hash": config.config_hash(),
        "rules": rule_numbers(config),
        "grid": {k: grid[k] for k in GRID_FIELDS},
        "made_by": made_by,
        "thresholds_sha256": _digest(thresholds),
        "actions_sha256": _digest(actions),
    }
    return Certificate(thresholds, actions, meta)


def save(cert: Certificate, path: str | Path) -> Path:
    """Write atomically (a temporary file in the same folder, then a rename)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, suffix=".npz.tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            np.savez_compressed(
                f,
                thresholds=cert.thresholds,
                actions=cert.actions,
                meta=np.array(json.dumps(cert.meta, sort_keys=True)),
            )
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def load(path: str | Path) -> Certificate:
    """Read and validate a certificate file; :class:`CertificateError` names what is wrong."""
    path = Path(path)
    try:
        raw = path.read_bytes()
        with np.load(io.BytesIO(raw), allow_pickle=False) as z:
            thresholds = z["thresholds"]
            actions = z["actions"]
            meta = json.loads(str(z["meta"]))
    except (OSError, ValueError, KeyError, zipfile.BadZipFile, EOFError, json.JSONDecodeError) as e:
        raise CertificateError(f"{path}: not a readable certificate ({type(e).__name__}: {e})") from e
    if not isinstance(meta, dict) or meta.get("format") != FORMAT:
        raise CertificateError(
            f"{path}: format {meta.get('format') if isinstance(meta, dict) else meta!r}, expected {FORMAT!r}"
        )
    for key in ("preset", "config_hash", "rules", "grid", "thresholds_sha256", "actions_sha256"):
        if key not in meta:
            raise CertificateError(f"{path}: meta lacks {key!r}")
    g = meta["grid"]
    missing = [k for k in GRID_FIELDS if k not in g]
    if missing:
        raise CertificateError(f"{path}: grid lacks {missing}")
    shape = (int(meta["rules"]["max_steps"]) + 1, int(g["n_theta"]), int(g["n_phi"]))
    for name, a, dtype in (("thresholds", thresholds, np.float32), ("actions", actions, np.uint8)):
        if a.shape != shape or a.dtype != dtype:
            raise CertificateError(
                f"{path}: {name} has shape {a.shape} {a.dtype}, expected {shape} {np.dtype(dtype)}"
            )
        if _digest(a) != meta[f"{name}_sha256"]:
            raise CertificateError(f"{path}: {name} do not match their SHA-256 in meta (edited or corrupted)")
    return Certificate(thresholds, actions, meta)
