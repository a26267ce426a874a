"""The transfer methods, one record each: how its policy's output becomes an action, which skills it reads
upstream, which of the paper's Table 1 rows it is compared with, and how reports name and colour it.

Every other module asks this registry: the params check (which names exist, which need the authors'
skills), the transfer envs (:func:`ist.transfer.make_method_env`: compose, select or the raw action),
the runs' upstream check (:mod:`ist.runs`), the tables' labels and the figures' colours. Adding a method
is one :class:`Method` here, the skill set it names in :func:`ist.transfer.load_skills` if it is a new
one, and its tests.
"""

from __future__ import annotations

from dataclasses import dataclass

#: How a policy's output reaches the env: ``compose`` (weights and a shared bias over k skills, Eq. 10),
#: ``select`` (scores over k skills, the highest one's action) or ``raw`` (the env's own action space).
ACTIONS = ("compose", "select", "raw")
#: The skill sets a method can read: the distilled independent skills, the DIAYN primitive skills, the
#: authors' published independent skills, and k skills whose every action is 0.
SKILL_SETS = ("independent", "primitive", "published", "zero")


@dataclass(frozen=True)
class Method:
    """One transfer method.

    ``action``: one of :data:`ACTIONS`. ``skills``: one of :data:`SKILL_SETS`, or None (``raw``).
    ``upstream``: the file its skills are read from in the default pipeline and what writes it (None
    where it reads none). ``bounded``: its skills' inputs are bounded by the key states' range
    (``transfer.input_clip``). ``source``: the ``pretrain.source`` it needs, if any. ``paper``: one of the
    paper's four. ``paper_row``: the paper's Table 1 row it is compared with. ``label``: its row in a
    table; ``colour``: its colour in every figure (a Matplotlib colour), the same whatever else is drawn.
    """

    name: str
    label: str
    colour: str
    action: str
    skills: str | None
    paper_row: str
    paper: bool = False
    upstream: tuple[str, str] | None = None
    bounded: bool = False
    source: str | None = None
    summary: str = ""

    def __post_init__(self) -> None:
        if self.action not in ACTIONS:
            raise ValueError(f"{self.name}: action must be one of {', '.join(ACTIONS)}, got {self.action!r}")
        if (self.skills is None) != (self.action == "raw"):
            raise ValueError(f"{self.name}: a method reads skills exactly when its action is not raw")
        if self.skills is not None and self.skills not in SKILL_SETS:
            raise ValueError(f"{self.name}: skills must be one of {', '.join(SKILL_SETS)}, got {self.skills!r}")


REGISTRY: dict[str, Method] = {m.name: m for m in (
    Method("ist", "IST", "tab:blue", "compose", "independent", "ist", paper=True,
           upstream=("data/skills/skills.pt", "distill_skills"), bounded=True,
           summary="weights alpha and a shared bias b over the |Z^| distilled independent skills (Eq. 10)"),
    Method("pst", "PST", "tab:orange", "compose", "primitive", "pst", paper=True,
           upstream=("data/diayn/policy.pt", "pretrain_diayn"), bounded=True,
           summary="the same composition over the |Z| primitive DIAYN skills"),
    Method("pss", "PSS", "tab:green", "select", "primitive", "pss", paper=True,
           upstream=("data/diayn/policy.pt", "pretrain_diayn"), bounded=True,
           summary="scores over the |Z| primitive skills; the env executes the highest one's action"),
    Method("sac", "SAC", "tab:red", "raw", None, "sac", paper=True,
           summary="the raw action space, learning from scratch"),
    Method("ist_published", "IST (published skills)", "tab:purple", "compose", "published", "ist",
           upstream=("data/authors/IcaNet.115.pt", "git checkout (data/authors ships with the repository)"),
           bounded=True, source="authors",
           summary="IST composing the authors' published independent skills as they are"),
    Method("bias", "bias alone", "tab:gray", "compose", "zero", "ist",
           summary="IST with every skill action 0: clip(b) on every joint"),
)}

#: The paper's four, in Table 1's order, then the methods beyond the paper.
PAPER_METHODS: tuple[str, ...] = tuple(n for n, m in REGISTRY.items() if m.paper)
EXTRA_METHODS: tuple[str, ...] = tuple(n for n, m in REGISTRY.items() if not m.paper)
ALL_METHODS: tuple[str, ...] = PAPER_METHODS + EXTRA_METHODS


def get(name: str) -> Method:
    """The method called ``name``; a ValueError names the known ones."""
    if name not in REGISTRY:
        raise ValueError(f"unknown method {name!r}; allowed: {', '.join(ALL_METHODS)}")
    return REGISTRY[name]


def label(name: str) -> str:
    """A method's row label (its name where it is not a known method)."""
    return REGISTRY[name].label if name in REGISTRY else name


def colour(name: str) -> str:
    """A method's colour in every figure (black where it is not a known method)."""
    return REGISTRY[name].colour if name in REGISTRY else "black"


def order_key(name: str) -> tuple[int, str]:
    """Sorts methods as the tables list them: the paper's four, then the others, then unknown names."""
    return (ALL_METHODS.index(name), name) if name in ALL_METHODS else (len(ALL_METHODS), name)
