"""The study: Table 1 on all nine levels, with seeds and intervals, beside the paper (Fig. 7, Fig. 8).

The study is the transfer stage run at a larger size, unit by unit, its outputs committed to git.
A study is a :class:`Study` (:mod:`~ist.study.studies`: its params file, runs, inputs and reports;
:data:`STUDIES` names them, the first by default), apart from the default pipeline's params.yaml and
data/. :mod:`~ist.study.train` trains its units (``ist study train``, the only writer of its runs).
One module a task: :mod:`~ist.study.plan` plans it (:func:`units`, :func:`estimate_minutes`),
:mod:`~ist.study.load` reads what the units wrote (:func:`load_runs`), :mod:`~ist.study.bootstrap`
gives the intervals, :mod:`~ist.study.tables` the tables (:func:`study_table`, :func:`differences`,
:func:`study_markdown`, :func:`flat_metrics`), :mod:`~ist.study.figures` the bands over seeds,
:mod:`~ist.study.frames` Fig. 8 and :mod:`~ist.study.compare` other runs beside the study's cells. All
are pure functions over plain data except the plotting and rendering functions, which write the files
they are given; the names are re-exported here.

The grid
--------
* main grid: the four methods (ist, pst, pss, sac) on the nine Table 1 levels (study/params.yaml
  ``envs``: hch, hca, hcu, three levels each), seeds ``study.seeds`` = 0, 1, 2, ``study.episodes`` =
  150 training episodes a run, at the default params (``transfer.alpha: auto``);
* the temperature arm: the four methods on the ``study.arm_levels`` (hch_d2.2_h0.3, one level) at
  the authors' fixed ``transfer.alpha`` = ``study.arm_alpha`` (0.5), same seeds and episodes.

A *unit* is one method on one family: its 3 levels x 3 seeds (9 runs) train as the transfer stage
would (one population, or one a level for the methods in ``study.by_level``), i.e.
``transfer.env=<family>``, ``transfer.methods=[<method>]``, ``transfer.seeds=[0,1,2]``, ``transfer.episodes=150`` (and ``transfer.alpha=0.5`` in the arm, whose
unit of a method trains the arm's level of the family alone: ``envs.hch.levels`` = that level, 3 runs).
That is 12 units in the main grid and 4 in the arm; :func:`estimate_minutes` bounds each one's time
(the slowest, PSS with its 1,000-step episodes, 4 hours at 100 member-steps/s; a level at a time,
``study.by_level``, each level is at most 80 minutes and is written when done).

Directory layout (the study runs root, default ``study/runs``)
---------------------------------------------------------------
::

    study/runs/
      alpha-auto/                      the main grid (transfer.alpha: auto)
        <method>/<family>/             one unit, e.g. alpha-auto/ist/hch/ (committed data: ist study train)
          summary.json                 {"method": m, "runs": [the runs' summary rows]}
          <level>/seed<s>/             one run, e.g. hch_d2.2_h0.3/seed0/
            episodes.tsv               episode, step, return, length, success (one row a training episode)
            eval.tsv                   episode, return, length, success (the final policy, deterministic)
            summary.json               method, family, level, seed, geometry, success_rate, eval_success_rate,
                                       mean_return, max_steps, ...
            policy.pt                  optional (Fig. 8 is drawn only where it is present)
      alpha-0.5/                       the temperature arm (transfer.alpha: 0.5): the same below it
        <method>/hch/...

A unit directory holds exactly what ``stages/transfer.py`` writes into ``data/transfer/<method>/``
today. :func:`load_runs` reads every ``seed<s>/summary.json`` below the root whose path holds an
``alpha-<a>`` component (``auto`` or the fixed value as ``%g``); whatever lies between that
component and ``<level>/seed<s>`` is free, so ``alpha-auto/<method>/<level>/seed<s>`` is read as
well. Hidden directories (``.x.partial``, ``.x.old``: an output being swapped in) are skipped.
Nothing is inferred for a run that is not there: a missing unit is reported as missing.

The interval
------------
``success_rate`` of a cell is the paper's: per run, successful training episodes over all of them;
then the mean over the seeds. Its 95 % interval (:func:`bootstrap_ci`) is a two-level
(hierarchical) percentile bootstrap: 10,000 times, draw the seeds with replacement, then within
each drawn run draw its training episodes with replacement, and take the mean over the drawn seeds
of each drawn run's success rate; the interval is the 2.5 and 97.5 percentiles of those means
(generator seeded: the table is reproducible). The seed level carries the spread between runs,
the episode level the finite number of episodes within a run. With 3 seeds a seed-only bootstrap
is very coarse: its resampled means take only 10 distinct values (the multisets of 3 out of 3),
and 3 runs that happen to agree give a zero-width interval however few episodes they had; the
episode level fixes both. It assumes the episodes of a run exchangeable, which they are not
quite (a run improves as it trains), so the interval is a statement about the runs' overall
success rate, not about the final policy.
"""

from ist.params import FAMILIES, METHODS  # noqa: F401
from ist.study.bootstrap import CI_LEVEL, N_BOOT, bootstrap_ci, bootstrap_difference_ci  # noqa: F401
from ist.study.figures import budget_figure_files, figure_files, plot_curves  # noqa: F401
from ist.study.frames import render_ist_frames, render_policy_frames  # noqa: F401
from ist.study.load import Run, load_runs  # noqa: F401
from ist.study.plan import (MEASURED_MEMBER_STEPS_PER_S, Level, Unit, alpha_dir, episode_cap,  # noqa: F401
                            estimate_minutes, format_alpha, study_levels, units)
from ist.study.studies import FIRST, STUDIES, Study  # noqa: F401
from ist.study.tables import (BOOTSTRAP_SENTENCE, DIFFERENCE_COLUMNS, MISSING_CELL, PAPER_EPISODES,  # noqa: F401
                              PAPER_TABLE1, TABLE_COLUMNS, arm_only, beside_paper_markdown, cell_text, coverage,
                              difference_text, differences, differences_markdown, flat_metrics, paper_cell,
                              study_markdown, study_table, success_within,
                              table_markdown, TEMPERATURE_COLUMNS, temperature_differences, temperature_markdown,
                              verdict)
