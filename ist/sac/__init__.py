"""Soft Actor-Critic (a package; this step only moves the one module ``ist/sac.py`` to ``agent.py``)."""

from ist.sac.agent import *  # noqa: F401,F403
from ist.sac.agent import __doc__  # noqa: F401
