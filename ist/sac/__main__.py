"""``python -m ist.sac ENV_ID --steps N --seed S --json``: see :func:`ist.sac.cli.main`."""

import sys

from ist.sac.cli import main

try:
    main()
except ValueError as e:
    print(f"error: {e}", file=sys.stderr)
    sys.exit(2)
