"""Every submission form loads into a batched policy with its metadata and content hash."""

import sys
import textwrap

import numpy as np
import pytest

import gs_marl
from gs_marl.policies import GreedyShooter, RandomPolicy
from gs_marl.submissions.loading import SubmissionError, hash_directory, load_submission

OBS = np.array([[0.5, 0.0, 0.0], [0.6, 0.1, 1.0]])


def write(path, text):
    path.write_text(textwrap.dedent(text))
    return path


def test_file_with_policy_object(tmp_path):
    f = write(
        tmp_path / "mine.py",
        """
        from gs_marl.policies import RandomPolicy
        policy = RandomPolicy("blue", seed=3)
    """,
    )
    sub = load_submission(str(f))
    assert isinstance(sub.policy, RandomPolicy) and sub.policy.seed == 3
    assert sub.kind == "file" and sub.name == "mine" and sub.side == "blue"
    assert len(sub.content_hash) == 16


def test_file_with_make_policy_factory(tmp_path):
    f = write(
        tmp_path / "fac.py",
        """
        from gs_marl.policies import GreedyShooter
        def make_policy():
            return GreedyShooter("blue")
    """,
    )
    assert isinstance(gs_marl.load_policy(str(f)), GreedyShooter)


def test_file_attr_and_per_observation_callable(tmp_path):
    f = write(
        tmp_path / "fn.py",
        """
        def straight(obs):
            return 7
        def make_other():
            return straight
    """,
    )
    policy = gs_marl.load_policy(f"{f}:straight")
    out = policy.act(OBS)
    assert out.dtype == np.int64 and out.tolist() == [7, 7]
    # a zero-argument factory returning a per-observation callable is wrapped too
    assert gs_marl.load_policy(f"{f}:make_other").act(OBS).tolist() == [7, 7]


def test_module_attr_class_and_object():
    policy = gs_marl.load_policy("gs_marl.policies.pursuit:BrakeAndTurn")
    assert policy.act(OBS).shape == (2,)
    sub = load_submission("gs_marl.policies.pursuit:BrakeAndTurn")
    assert sub.kind == "module" and sub.content_hash


def test_directory_submission(tmp_path):
    d = tmp_path / "sub"
    d.mkdir()
    write(d / "helper.py", "SEED = 11\n")
    write(
        d / "policy.py",
        """
        from helper import SEED          # sibling modules import (weights live beside it too)
        from gs_marl.policies import RandomPolicy
        def make_policy():
            return RandomPolicy("blue", seed=SEED)
    """,
    )
    write(
        d / "submission.toml",
        """
        name = "mine"
        authors = ["a", "b"]
        side = "blue"
        entry_point = "policy.py:make_policy"
        description = "test"
        link = "https://example.org"
    """,
    )
    sub = load_submission(str(d))
    assert sub.name == "mine" and sub.policy.seed == 11 and sub.kind == "directory"
    assert sub.authors == ["a", "b"] and sub.link == "https://example.org"
    first = sub.content_hash
    (d / "__pycache__").mkdir(exist_ok=True)
    (d / "__pycache__" / "junk.pyc").write_bytes(b"x")
    assert load_submission(str(d)).content_hash == first  # caches are not content
    (d / "weights.bin").write_bytes(b"\x00\x01")
    assert load_submission(str(d)).content_hash != first  # weights are
    assert str(d) not in sys.path


def test_shipped_baselines_load():
    assert isinstance(gs_marl.load_policy("baselines/random"), RandomPolicy)
    assert isinstance(gs_marl.load_policy("baselines/pure_pursuit"), GreedyShooter)


@pytest.mark.parametrize(
    "toml, message",
    [
        ('entry_point = "p.py:make_policy"\n', "'name' is required"),
        ('name = "x"\nentry_point = "missing.py:f"\n', "not found"),
        ('name = "x"\nentry_point = "p.py:nope"\n', "no attribute 'nope'"),
        ('name = "x"\nentry_point = "p.py:make_policy"\nside = "green"\n', "side must be one of"),
        ('name = "x"\nentry_point = "p.py:make_policy"\ncolour = 1\n', "unknown key 'colour'"),
        ('name = "x"\nentry_point = "p.py:make_policy"\nside = "red"\n', "plays side 'blue'"),
        ("name = [\n", "not valid TOML"),
    ],
)
def test_bad_manifests_are_clear(tmp_path, toml, message):
    write(
        tmp_path / "p.py",
        "from gs_marl.policies import RandomPolicy\ndef make_policy():\n    return RandomPolicy('blue')\n",
    )
    (tmp_path / "submission.toml").write_text(toml)
    with pytest.raises(SubmissionError, match=message):
        load_submission(str(tmp_path))


def test_bad_specs_are_clear(tmp_path):
    with pytest.raises(SubmissionError, match="no submission.toml"):
        load_submission(str(tmp_path))
    with pytest.raises(SubmissionError, match="no such file"):
        load_submission(str(tmp_path / "nope.py"))
    with pytest.raises(SubmissionError, match="cannot import"):
        load_submission("no_such_package_xyz.mod:policy")
    empty = write(tmp_path / "empty.py", "x = 1\n")
    with pytest.raises(SubmissionError, match="neither policy nor make_policy"):
        load_submission(str(empty))
    with pytest.raises(SubmissionError, match="not a policy"):
        load_submission(f"{empty}:x")
    boom = write(tmp_path / "boom.py", "def make_policy():\n    raise RuntimeError('no weights')\n")
    with pytest.raises(SubmissionError, match="no weights"):
        load_submission(str(boom))


def _listed_submission(d, files):
    d.mkdir()
    write(
        d / "policy.py",
        "from gs_marl.policies import RandomPolicy\ndef make_policy():\n    return RandomPolicy('blue')\n",
    )
    write(d / "weights.bin", "w1\n")
    write(d / "README.md", "notes\n")
    (d / "submission.toml").write_text(
        f'name = "listed"\nentry_point = "policy.py:make_policy"\nfiles = {files}\n'
    )
    return d


def test_manifest_files_bound_the_content_hash(tmp_path):
    d = _listed_submission(tmp_path / "sub", '["policy.py", "weights.bin"]')
    first = load_submission(str(d)).content_hash
    assert hash_directory(d) == first  # the board's changed-row check hashes the same files
    write(d / "README.md", "other notes\n")
    write(d / "scratch.py", "x = 1\n")
    assert load_submission(str(d)).content_hash == first  # not listed: not content
    write(d / "weights.bin", "w2\n")
    assert load_submission(str(d)).content_hash != first  # listed: content
    second = load_submission(str(d)).content_hash
    (d / "submission.toml").write_text((d / "submission.toml").read_text() + 'description = "d"\n')
    assert load_submission(str(d)).content_hash != second  # the manifest always is


def test_manifest_without_files_hashes_every_file(tmp_path):
    d = tmp_path / "sub"
    d.mkdir()
    write(
        d / "policy.py",
        "from gs_marl.policies import RandomPolicy\ndef make_policy():\n    return RandomPolicy('blue')\n",
    )
    write(d / "submission.toml", 'name = "all"\nentry_point = "policy.py:make_policy"\n')
    first = load_submission(str(d)).content_hash
    write(d / "README.md", "notes\n")
    assert load_submission(str(d)).content_hash != first


@pytest.mark.parametrize(
    "files, message",
    [
        ('["/etc/passwd", "policy.py"]', "'files' entry '/etc/passwd' must be a path inside"),
        ('["../policy.py", "policy.py"]', "'files' entry '../policy.py' must be a path inside"),
        ('["policy.py", "sub/../../x"]', "'files' entry 'sub/../../x' must be a path inside"),
        ('["policy.py", "missing.pt"]', "'files' entry 'missing.pt' is not a file"),
        ('["weights.bin"]', "must list the entry point's file 'policy.py'"),
        ("[]", "'files' must be a non-empty list"),
        ('"policy.py"', "'files' must be a non-empty list"),
    ],
)
def test_bad_manifest_files_are_clear(tmp_path, files, message):
    d = _listed_submission(tmp_path / "sub", files)
    with pytest.raises(SubmissionError, match=message):
        load_submission(str(d))
    with pytest.raises(ValueError, match=message):
        hash_directory(d)
