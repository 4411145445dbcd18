"""Turning a submission spec into a policy, with the metadata that stamps its results.

A spec is one of::

    package.module:attr        an importable object (or package.module: its policy/make_policy)
    path/to/file.py            a file defining ``policy`` (an object) or ``make_policy()``
    path/to/file.py:attr       a file and the name of the object or factory in it
    path/to/dir                a submission directory with a ``submission.toml`` manifest

ATTR is a policy object (anything with ``act``), a class or zero-argument factory that
returns one, or a plain per-observation callable ``fn(obs[3]) -> action``, which
:func:`gs_marl.policies.as_policy` wraps. The content hash covers the submission's files
(the whole directory, or the files its manifest lists, or the one file or module), so a board
row names exactly what produced it.
"""

from __future__ import annotations

import hashlib
import importlib
import importlib.util
import inspect
import sys
from dataclasses import dataclass, field
from pathlib import Path, PurePosixPath, PureWindowsPath
from typing import Any

from gs_marl.policies.base import as_policy, check_side
from gs_marl.variants import get_variant

try:  # Python 3.11+
    import tomllib
except ModuleNotFoundError:  # pragma: no cover - 3.10
    import tomli as tomllib

MANIFEST = "submission.toml"
#: Names looked up in a file or module given without ``:attr``, in this order.
DEFAULT_ATTRS = ("policy", "make_policy")
#: Never part of a content hash: caches and editor/VCS litter.
_IGNORED_PARTS = {"__pycache__", ".git", ".ipynb_checkpoints", ".pytest_cache"}
_IGNORED_SUFFIXES = {".pyc", ".pyo"}
_MANIFEST_KEYS = {
    "name",
    "authors",
    "side",
    "entry_point",
    "description",
    "link",
    "preset",
    "variant",
    "files",
    "reads",
}


class SubmissionError(ValueError):
    """The spec does not name a loadable submission (bad path, manifest or entry point)."""


@dataclass
class Submission:
    """A loaded submission: the policy plus what the board records about it."""

    policy: Any
    name: str
    spec: str
    side: str = "blue"
    content_hash: str = ""
    kind: str = "module"  #: "directory", "file" or "module"
    root: Path | None = None  #: the submission directory, or the file's directory
    authors: list[str] = field(default_factory=list)
    description: str = ""
    link: str = ""
    preset: str = ""
    #: the id of the variant it was trained for (the manifest's ``variant``); "" is reference
    variant: str = ""

    def metadata(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "spec": self.spec,
            "side": self.side,
            "kind": self.kind,
            "content_hash": self.content_hash,
            "authors": list(self.authors),
            "description": self.description,
            "link": self.link,
            "preset": self.preset,
            "variant": self.variant or _trained_variant(None, ""),
        }


# --------------------------------------------------------------------------- public API
def load_policy(spec: str | Path, side: str | None = None) -> Any:
    """The policy a spec names, in the batched protocol (see the module docstring)."""
    return load_submission(spec, side=side).policy


def load_submission(spec: str | Path, side: str | None = None) -> Submission:
    """Load a spec into a :class:`Submission` (policy, name, side, content hash, manifest)."""
    text = str(spec)
    path = Path(text)
    if path.is_dir():
        return _load_directory(path, text, side)
    file_part, attr = split_spec(text)
    if file_part.endswith(".py"):
        file_path = Path(file_part)
        if not file_path.is_file():
            raise SubmissionError(f"{text}: no such file {file_path}")
        obj = _attr_of(import_file(file_path), attr, text)
        sub = Submission(
            policy=None,
            name=file_path.stem,
            spec=text,
            kind="file",
            root=file_path.parent.resolve(),
            content_hash=hash_files([file_path]),
        )
    elif path.exists():
        raise SubmissionError(
            f"{text}: not a submission (a directory with {MANIFEST}, a .py file, or package.module:attr)"
        )
    else:
        if not _looks_like_module(file_part):
            raise SubmissionError(f"{text}: no such file or directory, and not a package.module:attr spec")
        try:
            module = importlib.import_module(file_part)
        except ImportError as exc:
            raise SubmissionError(f"{text}: cannot import {file_part!r}: {exc}") from exc
        obj = _attr_of(module, attr, text)
        source = getattr(module, "__file__", None)
        digest = hash_files([Path(source)]) if source else _hash_bytes(file_part.encode())
        sub = Submission(policy=None, name=text, spec=text, kind="module", content_hash=digest)
    sub.policy = _instantiate(obj, text, side)
    sub.side = check_side(getattr(sub.policy, "side", side or "blue"))
    return sub


def spec_problem(spec: str | Path) -> str:
    """Why ``spec`` cannot be a submission spec, or "" when it has a spec's form: an existing
    directory with a manifest, an existing ``.py`` file (``FILE.py[:attr]``) or a
    ``package.module[:attr]`` name. Reads the file system only; imports nothing."""
    text = str(spec)
    path = Path(text)
    if path.is_dir():
        return "" if find_manifest(path) is not None else f"{text} has no {MANIFEST}"
    file_part, _ = split_spec(text)
    if file_part.endswith(".py"):
        return "" if Path(file_part).is_file() else f"no such file {file_part}"
    if path.exists():
        return f"{text} is neither a submission directory nor a .py file"
    if _looks_like_module(file_part):
        return ""
    return f"no such file or directory {text}, and not package.module:attr"


def find_manifest(path: str | Path) -> Path | None:
    """The directory's ``submission.toml``, or None."""
    candidate = Path(path) / MANIFEST
    return candidate if candidate.is_file() else None


def read_manifest(directory: str | Path) -> dict[str, Any]:
    """The validated manifest of a submission directory."""
    directory = Path(directory)
    manifest = directory / MANIFEST
    if not manifest.is_file():
        raise SubmissionError(f"{directory}: not a submission directory (no {MANIFEST})")
    try:
        data = tomllib.loads(manifest.read_text())
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise SubmissionError(f"{manifest}: not valid TOML ({exc})") from exc
    for key in ("name", "entry_point"):
        if not isinstance(data.get(key), str) or not data[key].strip():
            raise SubmissionError(f"{manifest}: {key!r} is required (a non-empty string)")
    unknown = sorted(set(data) - _MANIFEST_KEYS)
    if unknown:
        raise SubmissionError(
            f"{manifest}: unknown key {unknown[0]!r} (known: {', '.join(sorted(_MANIFEST_KEYS))})"
        )
    side = data.get("side", "blue")
    try:
        check_side(side)
    except ValueError as exc:
        raise SubmissionError(f"{manifest}: {exc}") from None
    authors = data.get("authors", [])
    if isinstance(authors, str):
        authors = [authors]
    if not isinstance(authors, list) or not all(isinstance(a, str) for a in authors):
        raise SubmissionError(f"{manifest}: 'authors' must be a list of strings")
    for key in ("description", "link", "preset"):
        if not isinstance(data.get(key, ""), str):
            raise SubmissionError(f"{manifest}: {key!r} must be a string")
    try:
        name = valid_name(data["name"])
    except ValueError as exc:
        raise SubmissionError(f"{manifest}: {exc}") from None
    entry_point = data["entry_point"].strip()
    files = _manifest_files(directory, data, entry_point) if "files" in data else None
    variant = _trained_variant(data.get("variant"), data.get("preset", ""), manifest)
    reads = _manifest_reads(directory, data.get("reads", []))
    return {
        "name": name,
        "entry_point": entry_point,
        "side": side,
        "authors": authors,
        "description": data.get("description", ""),
        "link": data.get("link", ""),
        "preset": data.get("preset", ""),
        "variant": variant,
        "files": files,
        "reads": reads,
    }


def valid_name(name: str) -> str:
    """A board name, stripped: non-empty, without , | quotes or newlines (a ValueError)."""
    name = name.strip()
    if not name or any(c in name for c in ',\n\r"|'):
        raise ValueError(f"name {name!r} must be non-empty, without , | quotes or newlines")
    return name


def repository_of(path: str | Path) -> Path | None:
    """The nearest directory at or above ``path`` holding ``.git`` or ``pyproject.toml``."""
    path = Path(path).resolve()
    for candidate in (path, *path.parents):
        if (candidate / ".git").exists() or (candidate / "pyproject.toml").is_file():
            return candidate
    return None


def _manifest_reads(directory: Path, reads: Any) -> list[Path]:
    """The manifest's ``reads``: paths (relative to the directory) the submission reads
    outside its folder, read-only under isolation; each must exist inside the submission's
    repository (:func:`repository_of`), so a manifest cannot open the rest of the machine."""
    manifest = directory / MANIFEST
    if not isinstance(reads, list) or not all(isinstance(r, str) and r.strip() for r in reads):
        raise SubmissionError(
            f"{manifest}: 'reads' must be a list of paths relative to the submission directory, got {reads!r}"
        )
    repository = repository_of(directory)
    out = []
    for entry in reads:
        target = (directory / entry.strip()).resolve()
        if repository is None or not target.is_relative_to(repository) or not target.exists():
            raise SubmissionError(
                f"{manifest}: 'reads' entry {entry!r} must name an existing "
                f"path inside the submission's repository ({repository})"
            )
        out.append(target)
    return out


def submission_reads(spec: str | Path) -> list[Path]:
    """What a submission may read when isolated (:mod:`gs_marl.sandbox.isolation`): its
    directory and the manifest's ``reads``, a file's directory, or an importable module's
    package. Reads TOML only and imports nothing (a module is found, not imported)."""
    text = str(spec)
    path = Path(text)
    if path.is_dir():
        return [path.resolve(), *read_manifest(path)["reads"]]
    file_part, _ = split_spec(text)
    if file_part.endswith(".py"):
        return [Path(file_part).resolve().parent]
    top = file_part.split(".")[0]
    try:
        found = importlib.util.find_spec(top) if _looks_like_module(top) else None
    except (ImportError, ValueError):
        found = None
    if found is None:
        return []
    if found.submodule_search_locations:
        return [Path(p).resolve() for p in found.submodule_search_locations]
    return [Path(found.origin).resolve().parent] if found.origin else []


def _manifest_files(directory: Path, data: dict[str, Any], entry_point: str) -> list[str]:
    """The manifest's ``files``: paths inside the directory, each an existing file, the
    entry point's file among them (else the content hash would not cover the code that runs)."""
    manifest = directory / MANIFEST
    files = data["files"]
    if not isinstance(files, list) or not files or not all(isinstance(f, str) and f.strip() for f in files):
        raise SubmissionError(
            f"{manifest}: 'files' must be a non-empty list of paths "
            f"relative to the submission directory, got {files!r}"
        )
    out = []
    for entry in files:
        relative = PurePosixPath(entry.strip().replace("\\", "/"))
        if (
            relative.is_absolute()
            or PureWindowsPath(entry).is_absolute()
            or PureWindowsPath(entry).drive
            or ".." in relative.parts
        ):
            raise SubmissionError(
                f"{manifest}: 'files' entry {entry!r} must be a path inside "
                "the submission directory (not absolute, no '..')"
            )
        if not (directory / relative).is_file():
            raise SubmissionError(f"{manifest}: 'files' entry {entry!r} is not a file in {directory}")
        out.append(relative.as_posix())
    entry_file, _ = split_spec(entry_point)
    if entry_file.endswith(".py") and PurePosixPath(entry_file).as_posix() not in out:
        raise SubmissionError(
            f"{manifest}: 'files' must list the entry point's file {entry_file!r} (got {files!r})"
        )
    return sorted(set(out))


def content_hash_of(spec: str | Path) -> str | None:
    """The content hash a load of ``spec`` would record, read without running its code: of
    the directory or the ``.py`` file; None for a ``package.module:attr`` spec (or a path that
    does not exist)."""
    path = Path(str(spec))
    if path.is_dir():
        return hash_directory(path)
    file_part, _ = split_spec(str(spec))
    if file_part.endswith(".py") and Path(file_part).is_file():
        return hash_files([Path(file_part)])
    return None


def hash_directory(directory: str | Path) -> str:
    """Content hash of a directory (relative paths and bytes, sorted): of every file under it,
    or, when its ``submission.toml`` has a ``files`` list, of the manifest and those files only."""
    directory = Path(directory)
    listed = _listed_files(directory)
    if listed is not None:
        return hash_files(
            [directory / MANIFEST] + [directory / f for f in listed if f != MANIFEST], base=directory
        )
    files = [p for p in directory.rglob("*") if p.is_file() and not _ignored(p.relative_to(directory))]
    return hash_files(files, base=directory)


def hash_files(files, base: Path | None = None) -> str:
    h = hashlib.sha256()
    for p in sorted(Path(f) for f in files):
        label = p.relative_to(base).as_posix() if base is not None else p.name
        data = p.read_bytes()
        h.update(f"{label}\0{len(data)}\0".encode())
        h.update(data)
    return h.hexdigest()[:16]


# --------------------------------------------------------------------------- internals
def _listed_files(directory: Path) -> list[str] | None:
    """The validated ``files`` of the directory's manifest; None without that key (or without
    a readable manifest: such a directory is hashed whole and fails to load on its own)."""
    manifest = directory / MANIFEST
    try:
        data = tomllib.loads(manifest.read_text())
    except (OSError, tomllib.TOMLDecodeError, UnicodeDecodeError):
        return None
    if "files" not in data:
        return None
    entry_point = data.get("entry_point")
    return _manifest_files(directory, data, entry_point.strip() if isinstance(entry_point, str) else "")


def _load_directory(directory: Path, spec: str, side: str | None) -> Submission:
    meta = read_manifest(directory)
    if side is not None and meta["side"] != side:
        raise SubmissionError(f"{spec}: manifest says side {meta['side']!r}, {side!r} was asked for")
    entry = meta["entry_point"]
    file_part, attr = split_spec(entry)
    if file_part.endswith(".py"):
        target = directory / file_part
        if not target.is_file():
            raise SubmissionError(f"{directory / MANIFEST}: entry_point file {file_part!r} not found")
        obj = _attr_of(import_file(target, extra_path=directory), attr, spec)
    else:
        if not _looks_like_module(file_part):
            raise SubmissionError(
                f"{directory / MANIFEST}: entry_point {entry!r} is neither "
                "FILE.py:ATTR nor package.module:attr"
            )
        sys.path.insert(0, str(directory.resolve()))
        try:
            module = importlib.import_module(file_part)
        except ImportError as exc:
            raise SubmissionError(f"{spec}: cannot import {file_part!r}: {exc}") from exc
        finally:
            _remove_path(directory)
        obj = _attr_of(module, attr, spec)
    policy = _instantiate(obj, spec, meta["side"])
    return Submission(
        policy=policy,
        name=meta["name"],
        spec=spec,
        side=meta["side"],
        content_hash=hash_directory(directory),
        kind="directory",
        root=directory.resolve(),
        authors=meta["authors"],
        description=meta["description"],
        link=meta["link"],
        preset=meta["preset"],
        variant=meta["variant"],
    )


def _trained_variant(value: Any, preset: str, manifest: Path | None = None) -> str:
    """The id of the variant a submission was trained for: the manifest's ``variant`` (a
    registered variant's name or id); without it the ``preset`` when that names a variant
    (``preset = "paper"``), else reference."""
    if value is None:
        try:
            return get_variant(preset or "reference").id
        except ValueError:
            return get_variant("reference").id
    if not isinstance(value, str) or not value.strip():
        raise SubmissionError(
            f"{manifest}: 'variant' must be a registered variant's name or id "
            f"(`gs-marl variants` lists them), got {value!r}"
        )
    try:
        return get_variant(value.strip()).id
    except ValueError as exc:
        raise SubmissionError(f"{manifest}: 'variant' = {value!r}: {exc}") from None


def split_spec(text: str) -> tuple[str, str | None]:
    """``"path/file.py:attr"`` as ``("path/file.py", "attr")``; no attribute is None."""
    # A Windows drive letter ("C:\\...") is not an attribute separator.
    head, sep, tail = text.rpartition(":")
    if not sep or not tail or "/" in tail or "\\" in tail or (len(head) == 1 and head.isalpha()):
        return text, None
    return head, tail


def _looks_like_module(name: str) -> bool:
    return bool(name) and all(part.isidentifier() for part in name.split("."))


def import_file(
    path: str | Path,
    extra_path: str | Path | None = None,
    *,
    prefix: str = "_gs_marl_submission_",
    importable_directory: bool = True,
):
    """Import a .py file by path, once per process, under a module name of its own.

    The name, ``PREFIX STEM_DIGEST``, is derived from the file's resolved path, so two files
    called ``model.py`` in two submissions never collide, and a file imported twice is the same
    module. Its directory (or ``extra_path``) is importable while it runs, unless
    ``importable_directory`` is false (a trainer's files, :func:`gs_marl.training.load_module`).
    How a submission's ``policy.py`` loads a file beside it, e.g.
    ``model = import_file(Path(__file__).parent / "model.py")``. A file that raises leaves no
    module behind.
    """
    path = Path(path)
    path = path.resolve()
    digest = hashlib.sha256(str(path).encode()).hexdigest()[:12]
    name = f"{prefix}{path.stem}_{digest}"
    if name in sys.modules:
        return sys.modules[name]
    spec = importlib.util.spec_from_file_location(name, path)
    if spec is None or spec.loader is None:
        raise SubmissionError(f"{path}: cannot be imported")
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    directory = (extra_path or path.parent).resolve() if importable_directory else None
    if directory is not None:
        sys.path.insert(0, str(directory))
    try:
        spec.loader.exec_module(module)
    except BaseException:
        sys.modules.pop(name, None)
        raise
    finally:
        if directory is not None:
            _remove_path(directory)
    return module


def _remove_path(directory: Path) -> None:
    text = str(Path(directory).resolve())
    if text in sys.path:
        sys.path.remove(text)


def _attr_of(module, attr: str | None, spec: str) -> Any:
    if attr is not None:
        obj = module
        for part in attr.split("."):
            if not hasattr(obj, part):
                raise SubmissionError(
                    f"{spec}: {getattr(module, '__name__', module)!r} has no attribute {attr!r}"
                )
            obj = getattr(obj, part)
        return obj
    for name in DEFAULT_ATTRS:
        if hasattr(module, name):
            return getattr(module, name)
    raise SubmissionError(
        f"{spec}: defines neither {' nor '.join(DEFAULT_ATTRS)} (or name the object: SPEC:attr)"
    )


def _instantiate(obj: Any, spec: str, side: str | None) -> Any:
    """A policy object from an object, a class, a factory or a per-observation callable."""
    if isinstance(obj, type) or (
        not callable(getattr(obj, "act", None)) and callable(obj) and _is_factory(obj)
    ):
        try:
            obj = obj()
        except Exception as exc:
            raise SubmissionError(
                f"{spec}: calling the factory {obj!r} failed: {type(exc).__name__}: {exc}"
            ) from exc
    try:
        return as_policy(obj, side)
    except (TypeError, ValueError) as exc:
        raise SubmissionError(f"{spec}: {exc}") from None


def _is_factory(fn: Any) -> bool:
    """True for a callable needing no argument (a factory), False for ``fn(obs)``."""
    try:
        params = inspect.signature(fn).parameters.values()
    except (TypeError, ValueError):
        return False
    required = [
        p for p in params if p.default is p.empty and p.kind in (p.POSITIONAL_ONLY, p.POSITIONAL_OR_KEYWORD)
    ]
    return not required


def _ignored(relative: Path) -> bool:
    return any(part in _IGNORED_PARTS for part in relative.parts) or relative.suffix in _IGNORED_SUFFIXES


def _hash_bytes(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()[:16]
