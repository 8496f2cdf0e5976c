"""Evaluation: episodes on fixed task lists, policies as deployed, missions and their artifacts.

Nothing here knows MLflow: :mod:`prsa_cli.experiments.tracked_evaluation` logs what these
modules produce, and ``prsa eval --model`` writes it to a folder.
"""
