"""Reporting: the paper's tables, figures and claims, and what the runs cost, from tracked runs.

Every number is recomputed from the per-episode records the evaluations logged
(:mod:`.eval_sets`), with the metric definitions of :mod:`prsa_cli.evaluation.metrics`.
"""
