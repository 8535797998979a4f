"""Learners that use ASRN: the tabular Q-learner here; deep learners import their own extras."""

from asrn.learners.tabular import TabularConfig, TabularQAgent, TabularRun, optimal_q, run_tabular

__all__ = ["TabularConfig", "TabularQAgent", "TabularRun", "optimal_q", "run_tabular"]
