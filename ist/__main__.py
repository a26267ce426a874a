"""``python -m ist``: the ``ist`` command (ist.cli)."""

from ist.cli import main

raise SystemExit(main())
