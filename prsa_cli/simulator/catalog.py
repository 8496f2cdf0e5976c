"""Named worlds of the paper, and the one entry point that loads any world.

The paper gives only a description and a size per world (Fig. 5(b), Fig. 6); the
layouts here are designed to match and live as ordinary world files in
``prsa_cli/simulator/worlds/*.toml`` (the same format users write):

========  ========  ==========================================================
name      size [m]  contents
========  ========  ==========================================================
train     10 x 10   static training world, 8 obstacles with wide passages
senv0     13 x 13   empty room
senv1     15 x 15   indoor, few obstacles
senv2     8 x 15    crowded indoor, dense obstacles
senv3     20 x 20   open space, no walls; tasks drawn within the central 16 x 16
denv0     12 x 12   narrow passages and dynamic obstacles
========  ========  ==========================================================

``denv0``'s obstacle speed is a parameter of the simulator (``dynamic_speed``);
:data:`DENV0_SCENARIOS` holds the paper's three settings.
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path

from prsa_cli.errors import input_error
from prsa_cli.simulator.geometry import WorldSpec

BUILTIN_WORLDS = ("train", "senv0", "senv1", "senv2", "senv3", "denv0")

# section 5.4: S static (v = 0), D1 slow (v = 0.2 m/s), D2 fast (v = 0.4 m/s)
DENV0_SCENARIOS: dict[str, float] = {"S": 0.0, "D1": 0.2, "D2": 0.4}  # [m/s]

_loaded: dict[str, WorldSpec] = {}


def builtin_world_names() -> list[str]:
    """Names of the paper's worlds, in the paper's order."""
    return list(BUILTIN_WORLDS)


def builtin_world_path(name: str) -> Path:
    """Path of a built-in world's TOML file."""
    return Path(str(resources.files("prsa_cli.simulator") / "worlds" / f"{name}.toml"))


def load_world(name_or_path: str | Path) -> WorldSpec:
    """A built-in world by name, a ``*.toml`` world file, or a ROS map ``*.yaml``.

    Built-in worlds are loaded once per process and shared (a :class:`WorldSpec` is
    immutable). Every problem with the input is an :class:`~prsa_cli.errors.InputError`.
    """
    from prsa_cli.simulator.rosmap import load_ros_map
    from prsa_cli.simulator.worldfile import load_world_file

    if isinstance(name_or_path, str) and name_or_path in BUILTIN_WORLDS:
        world = _loaded.get(name_or_path)
        if world is None:
            world = load_world_file(builtin_world_path(name_or_path))
            _loaded[name_or_path] = world
        return world
    path = Path(name_or_path)
    suffix = path.suffix.lower()
    if suffix == ".toml":
        return load_world_file(path)
    if suffix in (".yaml", ".yml"):
        return load_ros_map(path)
    if path.exists():
        raise input_error(
            path,
            None,
            f"unknown world file type '{path.suffix}'",
            "use a .toml world file or a ROS map .yaml",
        )
    raise input_error(
        None,
        None,
        f"unknown world '{name_or_path}': not a built-in world and no such file",
        f"use one of {', '.join(BUILTIN_WORLDS)}, a .toml world file or a ROS map .yaml",
    )
