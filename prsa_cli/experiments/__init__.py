"""Experiments: specs, the training and evaluation runners, sweeps, tables and figures."""
