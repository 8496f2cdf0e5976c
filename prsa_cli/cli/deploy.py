"""``prsa export-policy``: a policy for a robot, as ONNX and a JSON description."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from prsa_cli.cli.common import friendly_errors


@friendly_errors
def export_policy(
    policy: Annotated[
        str, typer.Argument(help="A shipped policy name, a .safetensors policy file, or a training run id.")
    ],
    out: Annotated[Path, typer.Option("--out", "-o", help="Folder for policy.onnx and policy.json.")],
) -> None:
    """Write policy.onnx (observation in, [v m/s, w rad/s] out) and policy.json (how to build the
    observation from a LiDAR and odometry, the action limits, where the policy came from)."""
    import tempfile

    from prsa_cli.deploy.onnx_policy import export_onnx
    from prsa_cli.errors import InputError
    from prsa_cli.policies import policy_file_of_run, resolve

    try:
        resolved = resolve(policy)
    except InputError:
        if Path(policy).suffix or "/" in policy or len(policy) < 6:
            raise
        from prsa_cli.agents.policy_file import read_policy_file

        with tempfile.TemporaryDirectory(prefix="prsa-export-policy-") as tmp:
            path = Path(tmp) / f"run-{policy[:12]}.safetensors"
            policy_file_of_run(policy, path)  # a run id: its final policy
            resolved = read_policy_file(path)
            onnx_path, json_path = export_onnx(resolved, out)
    else:
        onnx_path, json_path = export_onnx(resolved, out)
    typer.echo(f"wrote {onnx_path} and {json_path}")


def register(app: typer.Typer) -> None:
    app.command("export-policy")(export_policy)
