"""The sandbox: every run of a submission's code happens in a contained child.

``verdicts``    VALID / INVALID / ERROR / TIMEOUT, :class:`Limits`, results as JSON
``guards``      a policy behind the checks, the guarded load, :class:`BoardGuard`
``child``       the contained child (reaper, isolation, memory cap, the task)
``parent``      :func:`run_contained`: the one entry point for "load this spec and do X"
``isolation``   the Landlock ruleset (reads limited, writes to a scratch folder)
``network``     the seccomp filter (no sockets: UDP, Unix, raw refused)
``validation``  the scoring task: two children, three plays, the replay (:func:`run`)
"""

# The imports below are the package's public names.
# ruff: noqa: F401
from gs_marl.sandbox.child import child_main
from gs_marl.sandbox.guards import BoardGuard, GuardedPolicy, GuardedRed, load_guarded
from gs_marl.sandbox.parent import (
    HASH_SEEDS,
    absolute_spec,
    child_environment,
    guard_holds_lock,
    isolation_available,
    run_contained,
)
from gs_marl.sandbox.validation import (
    ScoreRequest,
    check_and_score,
    play_tracks,
    run,
    score,
    score_task,
    verify_by_replay,
)
from gs_marl.sandbox.verdicts import (
    ERROR,
    GRACE_S,
    INVALID,
    STARTUP_S,
    TIMEOUT,
    VALID,
    Limits,
    PolicyFault,
    SandboxResult,
    Verdict,
    result_from_json,
    result_to_json,
)
