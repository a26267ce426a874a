"""The README and docs/ stay true: their params, paths and links exist, and the README stays a front page.

What is checked, in README.md and every docs/*.md:

* every ``-S key=value`` (or ``--set-param``) of a command is applied, with the other ``-S`` of the
  same command, to params.yaml and must pass ``ist.params.validate`` (a placeholder value such as
  ``N`` only needs its key to exist);
* every params key in backticks (``transfer.episodes``, ``executor.num_cpus: auto``) whose first part
  is a params group is a key of ``ist.params.SCHEMA`` or, for a study's keys (``study.seeds``), of
  ``ist.params.STUDY_SCHEMA`` (a study's params file);
* every repository path in backticks, in a code block or in a markdown link exists (``<x>`` and
  ``*`` match anything, ``{a,b}`` expands); a ``#anchor`` into a markdown page names one of its
  headings; a ``path::test_name`` names a function of that file; paths that stages generate are
  allowed by :data:`GENERATED`;
* every ``ist ...`` command (in a code block or span) names a subcommand of ``ist.cli.COMMANDS`` (or a
  group of them, ``ist study``), and each ``--option`` it gives is one of that subcommand's;
* every page of docs/ is linked from the README, every page says first what it is for, and the
  README is at most :data:`MAX_README_LINES` lines;
* every figure a page shows (``![...](path)``) is a PNG in the repository, generated or not, and the
  README's generated blocks are what ``ist study front`` draws from the committed tables.
"""

from __future__ import annotations

import argparse
import copy
import glob
import re
from pathlib import Path

import pytest
import yaml

from ist import params as ist_params

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
DOCS = sorted((ROOT / "docs").glob("*.md"))
MAX_README_LINES = 150

# Paths the docs may name that are not in a fresh clone: each is written by a command the docs give.
GENERATED = {
    "data/": "DVC stage outputs (only data/diayn is in git); `dvc repro` writes the rest",
    "study/": "the study's runs and inputs, written by `ist study train` and `ist study inputs`",
    "reports/study/": "the study's tables and figures, written by study/dvc.yaml's stages and `ist study reach`",
    "dvc_plots/": "written by `dvc plots show` / `dvc plots diff`",
    "reports/compare.": "your runs beside the study's, written by `ist study compare --out`",
    ".venv/": "the virtual environment .ci/install creates",
}
# Keys the docs name as removed: they must not come back into SCHEMA unnoticed.
REMOVED_KEYS = {"distill.input_clip": "replaced by transfer.input_clip"}
# Tokens that look like paths and are not: Gymnasium ids of the target envs.
NOT_PATHS = re.compile(r"^ist/(HalfCheetah|Walker2d)\w+-v\d+$")
EXTENSIONS = ("py", "md", "yaml", "yml", "lock", "toml", "json", "tsv", "csv", "png", "gif", "pt", "npz", "txt")
SCHEMAS = (ist_params.SCHEMA, ist_params.STUDY_SCHEMA)  # params.yaml's keys, and a study's params file's
GROUPS = list(dict.fromkeys(k for schema in SCHEMAS for k, v in schema.items() if isinstance(v, dict) or k == "envs"))
PLACEHOLDER = re.compile(r"^(?:[A-Z]|[A-Z_]+|<[^>]*>|\.\.\.|…)$")

FENCE = re.compile(r"^```[^\n]*\n(.*?)^```", re.S | re.M)
INLINE = re.compile(r"(?<!`)`([^`]+)`(?!`)")
LINK = re.compile(r"!?\[(?:[^\]\\]|\\.)*\]\(([^)\s]+)(?:\s+\"[^\"]*\")?\)")
SET = re.compile(r"(?:-S|--set-param)\s+(?:'([^']*)'|\"([^\"]*)\"|(\S+))")
KEY = re.compile(rf"(?<![\w./\-@])((?:{'|'.join(GROUPS)})(?:\.[A-Za-z_]\w*)+)")


# --- parsing ------------------------------------------------------------------------------------

def split_code(text: str) -> tuple[list[str], list[str], str]:
    """(the fenced blocks, the inline code spans, the prose with both removed)."""
    blocks = FENCE.findall(text)
    rest = FENCE.sub("\n", text)
    spans = [s.replace("\n", " ") for s in INLINE.findall(rest)]
    prose = INLINE.sub(" ", rest)
    return blocks, spans, prose


def commands(text: str) -> list[str]:
    """Every command line: each line of a code block (backslash continuations joined) and each code span."""
    blocks, spans, _ = split_code(text)
    lines = [ln for b in blocks for ln in b.replace("\\\n", " ").splitlines()]
    return [c.split(" # ", 1)[0] for c in lines + spans]


def slug(heading: str) -> str:
    """GitHub's anchor of a heading: lower case, markup and punctuation dropped, spaces to hyphens."""
    text = re.sub(r"[`*_]|\[([^\]]*)\]\([^)]*\)", lambda m: m.group(1) or "", heading.strip()).lower()
    return re.sub(r"[^\w\- ]", "", text).replace(" ", "-")


def anchors(md: Path) -> set[str]:
    out: set[str] = set()
    text = FENCE.sub("", md.read_text())
    for line in text.splitlines():
        m = re.match(r"^#{1,6}\s+(.*?)\s*#*\s*$", line)
        if m:
            base, n = slug(m.group(1)), 0
            while (s := base if n == 0 else f"{base}-{n}") in out:
                n += 1
            out.add(s)
    return out


# --- the checks: each returns a list of problems, empty when the text is true ------------------

def check_set_params(text: str, base: dict) -> list[str]:
    problems = []
    for cmd in commands(text):
        sets = [next(g for g in m.groups() if g is not None) for m in SET.finditer(cmd)]
        if not sets:
            continue
        p = copy.deepcopy(base)
        for s in sets:
            key, eq, value = s.partition("=")
            if not eq or not re.fullmatch(r"[A-Za-z_]\w*(?:\.[A-Za-z_]\w*)*", key):
                problems.append(f"-S {s!r}: not key=value ({cmd.strip()})")
                continue
            if not schema_has(key):
                problems.append(f"-S {key}: not a key of ist.params.SCHEMA ({cmd.strip()})")
                continue
            if PLACEHOLDER.match(value):
                continue  # a placeholder (N, <n>, ...): the key is known, the value is the reader's
            *groups, leaf = key.split(".")
            d = p
            for part in groups:
                d = d[part]
            d[leaf] = yaml.safe_load(value)
        try:
            ist_params.validate(p)
        except ist_params.ParamError as e:
            problems.append(f"{cmd.strip()}: {e}")
    return problems


def schema_has(key: str) -> bool:
    """``key`` (dotted) names a params key (of params.yaml or of a study's params file): a group's key, an
    ``envs.<family>.levels`` (or a body's, ``envs.walker2d.<family>``), a ``max_steps.<method>``."""
    parts = key.split(".")
    if len(parts) > 1 and parts[0] == "envs" and parts[1] in ist_params.BODY_NAMES[1:]:  # envs.walker2d.<family>
        parts = parts[:1] + parts[2:]
    if parts[0] == "envs":
        return len(parts) <= 3 and (len(parts) == 1 or parts[1] in ist_params.FAMILIES) \
            and (len(parts) < 3 or parts[2] in ("levels",) + ist_params.FAMILY_KEYS.get(parts[1], ()))
    return any(_schema_has(schema, parts) for schema in SCHEMAS)


def _schema_has(node, parts: list[str]) -> bool:
    for i, part in enumerate(parts):
        if not isinstance(node, dict) or part not in node:
            return (i == 2 and parts[1] == "max_steps" and part in ist_params.METHODS) and len(parts) == 3
        node = node[part]
    return True


def check_keys(text: str) -> list[str]:
    blocks, spans, _ = split_code(text)
    problems = []
    for code in blocks + spans:
        for m in KEY.finditer(code):
            key = re.sub(r"\[\d+\]$", "", m.group(1))
            if key.rsplit(".", 1)[-1] in EXTENSIONS:
                continue  # a file name (envs.png, transfer.py), not a key
            if key in REMOVED_KEYS:
                continue
            if not schema_has(key):
                problems.append(f"`{key}` is not a key of ist.params.SCHEMA")
    return problems


def expand(path: str) -> list[str]:
    """``reports/table.{md,csv}`` -> both; ``seed<s>`` and ``…`` -> glob wildcards."""
    m = re.search(r"\{([^{}]*,[^{}]*)\}", path)
    if m:
        return [q for alt in m.group(1).split(",") for q in expand(path[:m.start()] + alt + path[m.end():])]
    return [re.sub(r"<[^>]*>|…|\.\.\.", "*", path)]


def generated(path: str) -> bool:
    return any(path == g.rstrip("/") or path.startswith(g) for g in GENERATED)


def path_problem(path: str, base: Path) -> str | None:
    """Why ``path`` (relative to ``base``) does not name something in the repository, or None."""
    path, _, test_name = path.partition("::")
    path, _, anchor = path.partition("#")
    if not path:
        target = None
    else:
        full = (base / path).resolve()
        try:
            rel = full.relative_to(ROOT).as_posix()
        except ValueError:
            return f"{path}: outside the repository"
        if generated(rel + ("/" if path.endswith("/") else "")):
            return None
        matches = [Path(q) for pat in expand(str(full)) for q in glob.glob(pat)]
        if not matches:
            return f"{path}: no such file or directory"
        target = matches[0]
        if test_name and f"def {test_name}(" not in target.read_text():
            return f"{path}::{test_name}: no such test function"
    if anchor:
        md = target if target is not None else base
        if md.suffix == ".md" and anchor not in anchors(md):
            return f"{path}#{anchor}: no such heading in {md.relative_to(ROOT)}"
    return None


def path_tokens(code: str) -> list[str]:
    """The tokens of a code span or block that name repository paths."""
    top = {p.name for p in ROOT.iterdir()} | {g.split("/")[0] for g in GENERATED}
    out = []
    for tok in re.split(r"[\s()\"'`=;]+", code):
        tok = tok.lstrip("[").rstrip(",.:;]")  # not a leading "." (.ci/install)
        if not tok or tok.startswith(("/", "~", "$", "-", "http")) or NOT_PATHS.match(tok):
            continue
        if "::" not in tok and ":" in tok:
            tok = tok.split(":", 1)[0]  # study/dvc.yaml:tables names a stage of that file
        first = tok.split("/", 1)[0]
        has_ext = re.search(rf"\.(?:{'|'.join(EXTENSIONS)})(?:::\w+)?$", tok) is not None
        if "/" in tok and (first in top or has_ext) or tok in top:
            out.append(tok)
    return out


def check_paths(text: str, md: Path) -> list[str]:
    blocks, spans, prose = split_code(text)
    problems = []
    for code in blocks + spans:
        for tok in path_tokens(code):
            problem = path_problem(tok, ROOT)
            if problem:
                problems.append(f"`{tok}`: {problem}")
    for target in LINK.findall(prose):
        if re.match(r"^[a-z]+:", target):
            continue  # http:, https:, mailto:
        problem = path_problem(target, md.parent if target.split("#")[0] else md)
        if problem:
            problems.append(f"link ({target}): {problem}")
    return problems


def check_ist_commands(text: str) -> list[str]:
    """Every ``ist <words> [--options]`` names a subcommand (or a group of them) and only options it has."""
    from ist import cli

    leaves = {tuple(w.split()): args for w, _, args, _ in cli.COMMANDS}
    problems = []
    for cmd in commands(text):
        toks = [t.strip("[]") for t in cmd.split()]
        if len(toks) < 2 or toks[0] != "ist":
            continue  # not the command (`ist`, `ist/runs.py`, `ist.study`)
        words = tuple(t for t in toks[1:] if not t.startswith("-"))
        leaf = next((w for w in sorted(leaves, key=len, reverse=True) if words[:len(w)] == w), None)
        if leaf is None:
            if not any(w[:len(words)] == words for w in leaves) or not words:  # `ist study`: a group is fine
                if toks[1:] != ["--help"]:
                    problems.append(f"`{cmd.strip()}`: not an ist subcommand ({', '.join(' '.join(w) for w in leaves)})")
            continue
        p = argparse.ArgumentParser(add_help=True)
        leaves[leaf](p)
        opts = {o for a in p._actions for o in a.option_strings}
        problems += [f"`{cmd.strip()}`: ist {' '.join(leaf)} has no option {t.split('=')[0]}"
                     for t in toks if t.startswith("-") and t.split("=")[0] not in opts]
    return problems


def check_index(readme_text: str, pages: list[Path]) -> list[str]:
    _, _, prose = split_code(readme_text)
    linked = {(ROOT / t.split("#")[0]).resolve() for t in LINK.findall(prose) if not re.match(r"^[a-z]+:", t)}
    return [f"{p.relative_to(ROOT)} is not linked from the README" for p in pages if p.resolve() not in linked]


# --- the tests ----------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def base_params() -> dict:
    with open(ROOT / "params.yaml") as f:
        return yaml.safe_load(f)


PAGES = [README, *DOCS]
IDS = [p.relative_to(ROOT).as_posix() for p in PAGES]


def test_there_is_a_manual():
    assert len(DOCS) >= 5, [p.name for p in DOCS]


@pytest.mark.parametrize("page", PAGES, ids=IDS)
def test_every_set_param_is_accepted_by_ist_params(page: Path, base_params: dict):
    assert check_set_params(page.read_text(), base_params) == []


@pytest.mark.parametrize("page", PAGES, ids=IDS)
def test_every_params_key_named_is_a_key_of_the_schema(page: Path):
    assert check_keys(page.read_text()) == []


@pytest.mark.parametrize("page", PAGES, ids=IDS)
def test_every_path_and_link_exists(page: Path):
    assert check_paths(page.read_text(), page) == []


@pytest.mark.parametrize("page", PAGES, ids=IDS)
def test_every_ist_command_named_exists(page: Path):
    assert check_ist_commands(page.read_text()) == []


def test_every_docs_page_is_linked_from_the_readme():
    assert check_index(README.read_text(), DOCS) == []


def test_every_docs_page_says_first_what_it_is_for():
    for page in DOCS:
        lines = [ln for ln in page.read_text().splitlines() if ln.strip()]
        assert lines[0].startswith("# ") and lines[1].startswith("**What this page is for.**"), page.name


def test_the_readme_is_a_front_page():
    assert len(README.read_text().splitlines()) <= MAX_README_LINES


IMAGE = re.compile(r"!\[(?:[^\]\\]|\\.)*\]\(([^)\s]+)")


def check_images(text: str, md: Path) -> list[str]:
    """Every figure the page shows is a PNG file (a figure under a generated path too: the page shows it)."""
    _, _, prose = split_code(text)
    problems = []
    for target in IMAGE.findall(prose):
        path = (md.parent / target.split("#")[0]).resolve()
        if not path.is_file():
            problems.append(f"figure ({target}): no such file")
        elif path.read_bytes()[:8] != b"\x89PNG\r\n\x1a\n":
            problems.append(f"figure ({target}): not a PNG")
    return problems


@pytest.mark.parametrize("page", PAGES, ids=IDS)
def test_every_figure_shown_exists(page: Path):
    assert check_images(page.read_text(), page) == []


def test_check_images_catches_a_missing_figure_and_a_figure_that_is_not_a_png():
    problems = check_images("![a](reports/study/no-such-figure.png) and ![b](README.md)\n", README)
    assert problems == ["figure (reports/study/no-such-figure.png): no such file", "figure (README.md): not a PNG"]


def test_the_readme_shows_the_studys_figure():
    _, _, prose = split_code(README.read_text())
    assert "reports/study/authors/figures/table1.png" in IMAGE.findall(prose)


def test_ist_study_front_redraws_the_readmes_blocks_byte_for_byte():
    """``ist study front --check`` (:func:`ist.study.beside.front`): the README's blocks are the committed tables'."""
    from ist.study import beside
    from ist.study.studies import STUDIES

    blocks = beside.front_blocks(STUDIES["authors"], STUDIES["first"], STUDIES["walker2d"])
    assert set(blocks) == set(beside.FRONT_BLOCKS)
    text = README.read_text()
    assert beside.redraw(text, blocks) == text
    for name, body in blocks.items():
        assert f"<!-- {name} -->\n{body}<!-- /{name} -->" in text
    assert beside.front(README, check=True) == 0


def test_ist_study_front_puts_back_a_changed_block_and_names_a_missing_one(tmp_path: Path, capsys):
    from ist.params import ParamError
    from ist.study import beside
    from ist.study.studies import STUDIES

    text = README.read_text()
    edited = text.replace("| IST, our skills | 46.4 |", "| IST, our skills | 64.4 |", 1)
    assert edited != text
    readme = tmp_path / "README.md"
    readme.write_text(edited)
    assert beside.front(readme, check=True) == 1  # --check: a diff, nothing written
    assert "-| IST, our skills | 64.4 |" in capsys.readouterr().out and readme.read_text() == edited
    assert beside.front(readme) == 0 and readme.read_text() == text  # redrawn in place
    readme.write_text(text.replace("<!-- /authors-figure -->", ""))
    with pytest.raises(ParamError, match="authors-figure"):
        beside.front(readme, studies=(STUDIES["authors"], STUDIES["first"], STUDIES["walker2d"]))


def test_the_second_bodys_line_gives_each_run_method_its_cells_and_names_the_rest():
    """body_front: the methods in ``by_level``'s order with a cell per level (``not run yet`` where one level is
    missing), then the methods without a run; the budget in env steps where the study counts steps."""
    import pandas as pd

    from ist.study.beside import body_front
    from ist.study.plan import Level

    levels = [Level("hch", f"hch_d2.2_h{h}", {"d": 2.2, "h": h}) for h in (0.1, 0.2)]
    rows = [("sac", "hch_d2.2_h0.1", 0.305, 0.182, 0.404), ("sac", "hch_d2.2_h0.2", 0.084, 0.032, 0.125),
            ("bias", "hch_d2.2_h0.1", 0.5, 0.25, 0.75)]
    table = pd.DataFrame(rows, columns=["method", "level", "success_rate", "ci_low", "ci_high"])
    params = {"body": "walker2d", "study": {"seeds": [0, 1, 2], "steps": 120000, "episodes": 100000,
                                            "by_level": ["ist", "pst", "pss", "sac", "bias"]}}
    line = body_front(table, levels, params, Path("reports/study/walker2d"))
    assert line.startswith("**On a second body, Walker2d**, HCH d=2.2 h=0.1 and HCH d=2.2 h=0.2, 3 seeds × "
                           "120,000 env steps a run ([table](reports/study/walker2d/table.md), ")
    assert line.endswith("[results](docs/results.md#a-second-body)), success in % of the episodes each run "
                         "finished: SAC 30.5 [18.2, 40.4] and 8.4 [3.2, 12.5]; bias alone 50.0 [25.0, 75.0] and "
                         "not run yet; not run yet: IST, PST, PSS.\n")
    params["study"]["steps"] = None
    empty = body_front(table.iloc[:0], levels, params, Path("r"))
    assert "100,000 episodes a run" in empty
    assert empty.endswith("finished: not run yet: IST, PST, PSS, SAC, bias alone.\n")


def test_the_second_bodys_line_answers_with_ist_minus_bias_and_the_shared_share_once_both_have_runs():
    """body_front with ``differences`` and ``shared``: IST − bias alone per level with its verdict, then each run
    method's mean share over seeds (a level without runs: ``not run yet``); nothing of either before IST has a run."""
    import pandas as pd

    from ist.study.beside import body_front
    from ist.study.plan import Level

    levels = [Level("hch", f"hch_d2.2_h{h}", {"d": 2.2, "h": h}) for h in (0.1, 0.2)]
    table = pd.DataFrame([("ist", "hch_d2.2_h0.1", 0.4, 0.3, 0.5), ("bias", "hch_d2.2_h0.1", 0.2, 0.1, 0.3),
                          ("bias", "hch_d2.2_h0.2", 0.1, 0.0, 0.2)],
                         columns=["method", "level", "success_rate", "ci_low", "ci_high"])
    diffs = pd.DataFrame([("hch", "hch_d2.2_h0.1", "auto", "bias", 0.2, 0.05, 0.35),
                          ("hch", "hch_d2.2_h0.1", "auto", "sac", -0.1, -0.3, 0.1)],
                         columns=["family", "level", "alpha", "versus", "difference", "ci_low", "ci_high"])
    shared = pd.DataFrame([("ist", "auto", "hch_d2.2_h0.1", 0, 0.3), ("ist", "auto", "hch_d2.2_h0.1", 1, 0.5),
                           ("bias", "auto", "hch_d2.2_h0.1", 0, 1.0), ("bias", "auto", "hch_d2.2_h0.2", 0, 1.0)],
                          columns=["method", "alpha", "level", "seed", "shared"])
    params = {"body": "walker2d", "study": {"seeds": [0, 1, 2], "steps": 120000,
                                            "by_level": ["ist", "pst", "pss", "sac", "bias"]}}
    line = body_front(table, levels, params, Path("r"), differences=diffs, shared=shared)
    assert line.endswith("not run yet: PST, PSS, SAC. IST − bias alone, in points ([differences](r/differences.csv)): "
                         "+20.0 [+5.0, +35.0] (IST leads) and not run yet. Share of the final policies' control in one "
                         "action on all joints (1: bias alone's; [shared](r/shared.md)): IST 0.40 and not run yet; "
                         "bias alone 1.00 and 1.00.\n")
    without_ist = body_front(table[table["method"] != "ist"], levels, params, Path("r"), differences=diffs,
                             shared=shared)
    assert "IST − bias" not in without_ist and "Share" not in without_ist


def test_the_rate_grid_colours_each_cell_by_its_rate_in_its_column(tmp_path: Path):
    """plot_rate_grid: a 100 % cell is the colour map's darkest, left of a 0 % cell's palest, then the grey of the
    paper's '—'; a row of the wrong length is refused."""
    import matplotlib
    import matplotlib.image
    import numpy as np

    from ist.study.figures import plot_rate_grid
    from ist.study.plan import Level

    levels = [Level("hch", f"hch_d{d}_h0.3", {"d": d, "h": 0.3}) for d in (2.2, 3.2, 4.2, 5.2)]
    path = plot_rate_grid([("IST", "a row", [(100.0, None, None), (0.0, None, None), "failure", None])], levels,
                          tmp_path / "grid.png", "title")
    img = matplotlib.image.imread(path)[..., :3]
    cmap = matplotlib.colormaps["YlGnBu"]

    def columns(rgb) -> np.ndarray:  # the pixel columns where the colour fills a cell's height, not a letter's
        return np.nonzero((np.abs(img - np.asarray(rgb)[:3]).max(-1) < 0.02).sum(0) > 30)[0]

    dark, pale, grey = columns(cmap(1.0)), columns(cmap(0.0)), columns((0.88, 0.88, 0.88))
    assert min(len(dark), len(pale), len(grey)) > 50  # each a cell's width of pixels
    assert dark.max() < pale.min() and pale.max() < grey.min()  # in the order of the cells
    with pytest.raises(ValueError, match="4 cells"):
        plot_rate_grid([("IST", "short", [None])], levels, tmp_path / "bad.png", "title")


def test_the_readmes_figure_holds_the_readmes_table():
    """Each row of the figure (:func:`ist.study.beside.front_rows`) has the cells of the README's table's row of the
    same method and skills, to the table's 0.1 %."""
    from ist.study import beside
    from ist.study.studies import STUDIES

    grid, budget, ours, levels, _ = beside._committed(STUDIES["authors"], STUDIES["first"])
    cells_of = lambda ln: [c.strip() for c in ln.strip()[1:-1].split("|")]  # noqa: E731
    table = {cells_of(ln)[0]: cells_of(ln)[1:] for ln in beside.front_table(grid, budget, ours, levels).splitlines()[2:]}
    rows = {label: cells for _, label, cells in beside.front_rows(grid, budget, ours, levels)}
    pairs = [(front_label, fig_label) for front_label, where, m in beside.FRONT_ROWS
             for _, fig_label, w, fm in beside.FIGURE_ROWS if (w, fm) == (where, m)]
    assert len(pairs) == len(beside.FRONT_ROWS)  # every row of the table is in the figure
    for front_label, fig_label in pairs:
        shown = ["—" if c == "failure" else f"{c[0]:.1f}" for c in rows[fig_label]]
        assert [c.strip("*") for c in table[front_label]] == shown, front_label
    budget_row = rows["IST on their published skills, 1,000 episodes"]
    at_budget = set(budget[budget["method"] == "ist_published"]["level"])  # the levels it ran at 1,000 episodes
    assert [i for i, c in enumerate(budget_row) if c] == [i for i, lv in enumerate(levels) if lv.name in at_budget]
    rate, lo, hi = budget_row[[lv.name for lv in levels].index("hcu_h0.3")]
    assert lo < rate < hi and f"{rate:.1f} [{lo:.1f}, {hi:.1f}]" == table["IST, their published skills, 1000 episodes"][7]
    budget_labels = [k for k in table if k.endswith(" episodes")]
    assert "SAC, no skills, 1000 episodes" in budget_labels  # a method of the first study's rows keeps their label
    assert all(k.rsplit(", ", 1)[0] in {lb for lb, _, _ in beside.FRONT_ROWS} for k in budget_labels), budget_labels


def test_removed_keys_are_gone_from_the_schema():
    for key in REMOVED_KEYS:
        assert not schema_has(key), key


def test_the_checks_catch_what_they_are_for(base_params: dict, tmp_path: Path):
    """A made-up page with a bad key, a bad value, a missing path, a broken link and an unlinked page."""
    bad = (
        "Run `dvc exp run -S transfer.episodez=3` or\n\n"
        "```bash\ndvc exp run -S transfer.threads=0 -S 'transfer.seeds=[0,1]'\n```\n\n"
        "See `pretrain.no_such_key`, `study.no_such_key`, `stages/no_such_stage.py`, [a page](docs/no-such-page.md),\n"
        "[a section](docs/pipeline.md#no-such-heading) and `tests/test_docs.py::test_no_such_test`.\n"
    )
    set_problems = check_set_params(bad, base_params)
    assert any("transfer.episodez" in p for p in set_problems), set_problems
    assert any("transfer.threads" in p for p in set_problems), set_problems
    assert set(check_keys(bad)) == {"`transfer.episodez` is not a key of ist.params.SCHEMA",
                                    "`pretrain.no_such_key` is not a key of ist.params.SCHEMA",
                                    "`study.no_such_key` is not a key of ist.params.SCHEMA"}
    path_problems = check_paths(bad, README)
    for needle in ("stages/no_such_stage.py", "docs/no-such-page.md", "#no-such-heading", "test_no_such_test"):
        assert any(needle in p for p in path_problems), (needle, path_problems)
    assert check_index("[pipeline](docs/pipeline.md)", [ROOT / "docs" / "pipeline.md", ROOT / "docs" / "x.md"]) \
        == ["docs/x.md is not linked from the README"]
    cmds = check_ist_commands("```bash\nist study trian auto-ist-hch\nist study train auto-ist-hch --lvl 3\n```\n")
    assert len(cmds) == 2 and "not an ist subcommand" in cmds[0] and "ist study train has no option --lvl" in cmds[1]

    good = (
        "`dvc exp run -S transfer.env=all -S transfer.shards=N` and `transfer.max_steps.pss`,\n"
        "`envs.hcu.levels[0]`, `study.arm_alpha`, `reports/table.{md,csv}`, `data/transfer/<method>/`, "
        "`ist/HalfCheetahHurdle-v0`,\n"
        "[the stages](docs/pipeline.md#the-stages), `tests/test_docs.py::test_the_readme_is_a_front_page`.\n"
    )
    assert check_set_params(good, base_params) == []
    assert check_keys(good) == []
    assert check_paths(good, README) == []
    assert check_ist_commands("`ist study train auto-pss-hcu --level hcu_h0.3`, `ist study`, `ist --help`, "
                              "`ist authors inspect data/authors/x.pt`, `ist.study`\n") == []
