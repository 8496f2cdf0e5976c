"""prsa: learning-based mapless navigation for industrial mobile robots.

Importing the package registers the gymnasium environment ``prsa/MaplessNav-v0``.
The registration only records an entry-point string, so it does not import torch,
pymunk or mlflow; ``prsa --help`` stays fast.
"""

from __future__ import annotations

__version__ = "0.1.0"


from prsa_cli.env.registration import register_envs

register_envs()
