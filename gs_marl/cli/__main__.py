"""``python -m gs_marl.cli``: the ``gs-marl`` command."""

from gs_marl.cli import main

raise SystemExit(main())
