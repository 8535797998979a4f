"""Studies beyond the paper's limits: many boring arms, long games, changing games.

Each study is data, a runner, a plot and a report section, kept apart as in bsuite:

- :mod:`.config`: what each study runs (its settings, the strategies compared, the defaults);
- :mod:`.run`: runs them with the compiled simulator and writes ``curves.csv`` and ``summary.json``;
- :mod:`.plot`: draws each study's figure from those files only;
- :mod:`.report`: ``report.md`` and ``report.html`` over the studies run;
- :mod:`.cli`: ``asrn study many-boring|long-games|changing|all --out DIR``;
- :mod:`.sweep`: the ``karmed`` sweep experiment, for larger grids than the studies run.
"""

from asrn.experiments.studies.config import STUDIES

__all__ = ["STUDIES"]
