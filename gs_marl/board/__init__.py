"""The leaderboard: ``results.csv`` is the source of truth; README and figures derive from it.

Writing goes through :func:`update` (:mod:`gs_marl.board.commit`): the new rows replace any
earlier rows of the same (submission, track), the CSV is rewritten atomically (temp file,
then ``os.replace``) in a fixed row order, and the README and figures are regenerated; the
work is done without the board's lock, which is held only to check that the board is still
the one the work read and to write (short critical sections). So two
submissions at once both land, a failed submission (which never reaches :func:`update`)
changes nothing, and submitting identical content again leaves the file byte-identical.
A submission re-submitted under the same name with new content replaces its old rows:
one name, one row per track on the board.

Optional optimality gap: if ``optimal_capture.csv`` (the planner's output, columns
``preset,case,found_steps,lower_bound,certified,actions``) sits beside ``results.csv``, every
board row of a track played on the canonical cases against the greedy shooter gains
``gap_mean`` (mean over won cases the planner solved of steps-to-win minus the planner's
``found_steps``) and ``optimal_wins`` (cases won in at most the planner's time).

The held-out table (:func:`held_out_table`): per submission its win rate on each
``held-out@VARIANT`` track, the mean over the variants other than the one it was trained for
(the rows' ``trained_variant``), and the generalisation gap (its trained variant's win rate
minus that mean). If ``variant_capture.csv`` (``baselines/planner/variant_capture.py``: the
planner on the first cases of each variant's held-out suite) sits beside ``results.csv``, the
table gains the mean steps to win minus the planner's ``found_steps`` over the held-out
variants' won sample cases, and a table of the planner's own results per variant.

Red submissions (manifest ``side = "red"``) are scored against the field of blue
submissions: every blue with rows on the ``canonical`` track, loaded from its recorded spec,
plays the canonical cases against the red. Their rows (``side`` red, track
:data:`~gs_marl.scoring.tracks.RED_FIELD`, ``blue`` naming the blue) stay out of the blue
tables; :func:`red_table` summarises them for the README's red table.

``store``           ``results.csv`` and the files beside it, read and written
``tables``          the tables derived from the rows
``readme``          the README and figures rendered from the rows
``commit``          :func:`commit`, the one writer of ``results.csv``: :func:`update`, :func:`withdraw`
``exploitability``  the exploitability track (``exploitability.csv``)
"""

# The imports below are the package's public names.
# ruff: noqa: F401
from gs_marl.board import exploitability
from gs_marl.board.commit import (
    FIGURE_LOCK,
    Committed,
    commit,
    record_exploitability,
    state,
    update,
    withdraw,
)
from gs_marl.board.readme import (
    draw_figures,
    generate,
    held_out_markdown,
    markdown_tables,
    readme_text,
    red_markdown,
    submissions_section,
)
from gs_marl.board.store import (
    FIGURES,
    FLOAT_FORMAT,
    LOCK,
    OPTIMAL,
    PLANNED_KINDS,
    README,
    RESULTS,
    SUBMISSIONS,
    VARIANT_CAPTURE,
    merge,
    read_optimal,
    read_results,
    read_submission_notes,
    read_variant_capture,
    results_text,
    track_for,
    with_variant_columns,
    write_submission_notes,
)
from gs_marl.board.tables import (
    HELD_OUT_TITLE,
    blue_field,
    blue_rows,
    board_table,
    changed_rows,
    held_out_table,
    held_out_view,
    planner_summary,
    red_rows,
    red_table,
    stale_rows,
    terminal_tables,
)
from gs_marl.io import atomic_write, lock
