"""The standard-benchmark suite: does ASRN help, hurt, or change nothing on the tasks the field uses?

- :mod:`asrn.experiments.suite.tasks`: the task table (environment, budget, hyper-parameters,
  ``R_random``, ``R_ref``, each with its source);
- :mod:`asrn.experiments.suite.bsuite_score`: bsuite's score definitions.
"""
