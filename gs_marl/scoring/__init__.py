"""Scoring: load a submission, validate it in a sandbox, play the tracks, keep the board.

``loading``   spec -> policy + metadata (:func:`load_policy`, :func:`load_submission`)
``tracks``    the tracks (suite, configuration, red opponent)
``evaluate``  batched play -> tidy per-case rows -> summaries
``sandbox``   the same play in a child process under limits -> verdicts
``board``     ``leaderboard/results.csv`` and the README and figures generated from it
``commands``  the ``evaluate``, ``submit``, ``board`` and ``show`` commands
"""

from gs_marl.submissions.loading import Submission, SubmissionError, load_policy, load_submission

__all__ = ["Submission", "SubmissionError", "load_policy", "load_submission"]
