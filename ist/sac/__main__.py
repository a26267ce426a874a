"""``python -m ist.sac ENV_ID --steps N --seed S --json``."""

import sys

from ist.sac.agent import main

try:
    main()
except ValueError as e:
    print(f"error: {e}", file=sys.stderr)
    sys.exit(2)
