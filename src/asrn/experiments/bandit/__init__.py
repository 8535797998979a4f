"""The paper's bandit figures (1-5, and fig 5 with ASRN on), bsuite style: data, runs, analysis.

One module per concern, read in this order:

- fig 2's parameters, the one definition the demo, the presets, the sweep entry and the learner
  defaults read, are the bandit's reference settings: :data:`asrn.envs.bandit.FIG2` (the old
  name :mod:`~asrn.experiments.bandit.fig2` keeps an alias that warns);
- :mod:`~asrn.experiments.bandit.config`: one frozen config per figure and the two presets,
  ``reference`` (what made the published images) and ``paper`` (the paper's text);
- :mod:`~asrn.experiments.bandit.run`: the runs of the fast simulator, each writing a tidy CSV
  and a ``summary.json`` per figure (:mod:`~asrn.experiments.bandit.tidy` holds the file
  formats, :mod:`~asrn.experiments.bandit.measures` the quantities read from the runs);
- :mod:`~asrn.experiments.bandit.plot`: the figures, drawn from the saved files only;
- :mod:`~asrn.experiments.bandit.published`: what the paper and its figures state;
- :mod:`~asrn.experiments.bandit.report`: the published outcomes beside the measured ones;
- :mod:`~asrn.experiments.bandit.figures`: the table of figures (which run makes which figure,
  how it is plotted and reported, which files it writes) and the loop that reads it;
- :mod:`~asrn.experiments.bandit.sweep`: the ``bandit`` experiment of the sweep registry.

The command line is ``asrn reproduce`` (:mod:`asrn.experiments.reproduce`). This package
imports nothing on its own.
"""
