"""``ist``: the commands a person runs (a DVC stage is ``dvc repro``'s, in stages/).

One console script (pyproject.toml ``[project.scripts]``; also ``python -m ist``), one subcommand a
task. This module only parses arguments: each subcommand calls one function of the library, imported
when the subcommand runs (``ist --help`` imports nothing heavy). A bad argument or a bad param ends a
command with one line, ``error: ...``, on stderr and exit status 2 (:func:`ist.pipeline.run_stage`).
A study's commands take ``--study NAME`` (:data:`ist.study.studies.STUDIES`; default ``first``).
"""

from __future__ import annotations

import argparse
import sys
from typing import Callable


class Parser(argparse.ArgumentParser):
    """argparse with a one-line error (no usage block): ``error: ist study train: ...``, exit status 2."""

    def error(self, message: str):
        self.exit(2, f"error: {self.prog}: {message} (see {self.prog} --help)\n")


def _study(a):
    from ist.study.studies import get

    return get(a.study)


# --- what each subcommand runs ---------------------------------------------------------------------

def _study_list(a):
    from ist.study.train import list_units

    list_units(_study(a))


def _study_train(a):
    from ist.study.train import train

    train(_study(a), a.units, a.level)


def _study_compare(a):
    from ist.study.compare import compare_yours

    compare_yours(a.runs, _study(a), a.out, a.params)


def _study_reach(a):
    from ist.study.reach import write_reach

    write_reach(_study(a), a.families)


def _study_rebuilt_train(a):
    from ist.study import rebuilt

    rebuilt.train(a.method, a.level, a.out, a.alpha, _study(a))


def _study_rebuilt_compare(a):
    from ist.study import rebuilt

    rebuilt.compare(a.out, _study(a))


def _study_inputs(a):
    from ist.study import inputs

    inputs.command(_study(a), a.force)


def _study_flat(a):
    from ist.study.flat import command, default_out

    command(a.params, a.out or default_out(a.params), a.seeds, a.steps, a.d, a.heights, a.episodes)


def _study_front(a) -> int:
    from ist.study.beside import front

    return front(a.readme, a.check)


def _authors_inspect(a) -> int:
    from ist.params import ParamError

    try:
        from ist import authors  # the authors' checkpoints (ist/authors.py)
    except ModuleNotFoundError as e:
        if e.name != "ist.authors":
            raise
        raise ParamError("ist authors inspect: ist.authors is not in this work tree") from None
    return authors.main(["inspect", *a.paths])


# --- the parsers -----------------------------------------------------------------------------------

def _with_study(p: argparse.ArgumentParser) -> None:
    p.add_argument("--study", default="first", metavar="NAME", help="which study (default first)")


def _args_train(p):
    p.add_argument("units", nargs="+", metavar="UNIT", help="unit names, e.g. auto-ist-hch (ist study list names them)")
    p.add_argument("--level", metavar="LEVEL", help="only this level of a unit trained a level at a time "
                   "(study.by_level), e.g. hcu_h0.3: two levels of one unit side by side in two processes")
    _with_study(p)


def _args_compare(p):
    p.add_argument("--runs", default="data/transfer", help="your runs (default data/transfer)")
    p.add_argument("--out", default=None, help="also write the table to this markdown file, the numbers beside it (.csv)")
    p.add_argument("--params", default="params.yaml", help="whose transfer.alpha your runs have (default params.yaml)")
    _with_study(p)


def _args_reach(p):
    p.add_argument("--families", nargs="+", metavar="FAMILY", help="only these families (hch, hca, hcu); the other "
                   "families' rows are kept")
    _with_study(p)


def _args_rebuilt_train(p):
    p.add_argument("method", choices=["ist", "pst", "pss"])
    p.add_argument("level", help="a study level, e.g. hch_d2.2_h0.3")
    p.add_argument("--alpha", default="auto", help="the unit's temperature: auto, or the arm's (0.5)")
    p.add_argument("--out", default=None, help="where this build's runs go (default <study>/xeon-skills)")
    _with_study(p)


def _args_rebuilt_compare(p):
    p.add_argument("--out", default=None, help="the build's directory (default <study>/xeon-skills)")
    _with_study(p)


def _args_inputs(p):
    p.add_argument("--force", action="store_true", help="rewrite the study's inputs (every skill level would rerun)")
    _with_study(p)


def _args_flat(p):
    p.add_argument("--params", required=True, metavar="PATH", help="the params file whose body and transfer "
                   "hyperparameters SAC trains with (a study's, or params.yaml with body: walker2d)")
    p.add_argument("--out", default=None, help="where the runs and hurdles.csv go (default <the params' folder>/flat, "
                   "or that folder itself where it is a flat/ already)")
    p.add_argument("--seeds", type=int, nargs="+", default=[0], metavar="S", help="seeds (default 0)")
    p.add_argument("--steps", type=int, default=300_000, help="env steps a seed (default 300000)")
    p.add_argument("--d", type=float, default=2.2, help="the hurdles' finish line (m, default 2.2)")
    p.add_argument("--heights", type=float, nargs="+", default=[0.0, 0.05, 0.1, 0.15, 0.2, 0.25, 0.3], metavar="H",
                   help="hurdle heights to try the final policy on (m; 0: flat ground)")
    p.add_argument("--episodes", type=int, default=20, help="episodes a height and seed (default 20)")


def _args_front(p):
    p.add_argument("--readme", default="README.md", metavar="PATH", help="the README to redraw (default README.md)")
    p.add_argument("--check", action="store_true", help="write nothing: exit status 1 and a diff where a block differs")


def _args_inspect(p):
    p.add_argument("paths", nargs="+", metavar="PATH", help="checkpoint files (data/authors/...)")


#: Every subcommand: its words, its one line, its arguments, what it runs.
COMMANDS: list[tuple[str, str, Callable, Callable]] = [
    ("study list", "every unit of a study: levels done and its time bound", _with_study, _study_list),
    ("study train", "train study units (the only writer of a study's runs); refuses a complete unit and "
     "uncommitted code", _args_train, _study_train),
    ("study compare", "your transfer runs (data/transfer) beside the study's cells, over the same first episodes",
     _args_compare, _study_compare),
    ("study reach", "how far each of the study's final policies gets (reports/study/reach.{csv,md})",
     _args_reach, _study_reach),
    ("study rebuilt train", "a study level's seeds on skills rebuilt by another CPU (study/xeon-skills)",
     _args_rebuilt_train, _study_rebuilt_train),
    ("study rebuilt compare", "the rebuilt levels beside the study's cells (study/xeon-skills/comparison.md)",
     _args_rebuilt_compare, _study_rebuilt_compare),
    ("study inputs", "write the study's inputs (its skills, primitive skills, key states' bound) from data/",
     _args_inputs, _study_inputs),
    ("study flat", "SAC on a body's flat ground: the steps before it walks, and the hurdles that gait passes "
     "(a study's sizes)", _args_flat, _study_flat),
    ("study front", "redraw the README's generated blocks (the figure's caption, the side-by-side table) from the "
     "committed tables", _args_front, _study_front),
    ("authors inspect", "what an authors' checkpoint holds, as JSON", _args_inspect, _authors_inspect),
]


def parser() -> Parser:
    """The ``ist`` parser: a subcommand a word, as in :data:`COMMANDS`."""
    width = max(len(w) for w, *_ in COMMANDS) + 6
    top = Parser(prog="ist", formatter_class=argparse.RawDescriptionHelpFormatter,
                 description="The commands of the IST project that a person runs (the pipeline's stages are "
                             "`dvc repro`'s).",
                 epilog="commands:\n" + "\n".join(f"  {'ist ' + w:{width}s}{line}" for w, line, *_ in COMMANDS)
                 + "\n\n`ist COMMAND --help` for a command's arguments.")
    groups: dict[str, argparse._SubParsersAction] = {"": top.add_subparsers(dest="command", metavar="COMMAND",
                                                                            required=True)}
    made: dict[str, argparse.ArgumentParser] = {"": top}
    for words, line, args, run in COMMANDS:
        parts = words.split()
        for i in range(1, len(parts)):  # the groups on the way: `study`, `study rebuilt`
            group = " ".join(parts[:i])
            if group not in made:
                parent = groups[" ".join(parts[:i - 1])]
                sub = [(w, ln) for w, ln, *_ in COMMANDS if w.startswith(group + " ")]
                made[group] = parent.add_parser(
                    parts[i - 1], help=f"{', '.join(w[len(group) + 1:] for w, _ in sub)}",
                    formatter_class=argparse.RawDescriptionHelpFormatter,
                    description="\n".join(f"ist {w}: {ln}" for w, ln in sub))
                groups[group] = made[group].add_subparsers(dest=f"command_{i}", metavar="COMMAND", required=True)
        leaf = groups[" ".join(parts[:-1])].add_parser(parts[-1], help=line, description=line[0].upper() + line[1:])
        args(leaf)
        leaf.set_defaults(run=run)
    return top


def main(argv: list[str] | None = None) -> int:
    """Run ``ist`` with ``argv`` (default the command line); returns the exit status."""
    from ist import pipeline

    a = parser().parse_args(sys.argv[1:] if argv is None else argv)
    return pipeline.run_stage(a.run, a) or 0
