"""The paper's experiments: each is a config (data), a runner and an analysis/plot."""
