"""``manduca navigate``: reach a goal pose by chaining learned gaits, around obstacles,
with closed-loop replanning.

    from host.navigate import build_library, plan, Settings, load_arena, Arena
    lib = build_library(rewards, top=3)         # primitives of every task's best gaits
    p = plan(lib, Arena(), (0, 0, 0), 0, (300, 150, 90), Settings(tolerance=(10, 10)))
    p.segments, p.cost, p.to_json()

``host.navigate.executor`` runs a plan on the device and replans from the measured pose.
Only the CLI (``host.cli.navigate_cmds``) uses this package.
"""

from host.navigate.arena import Arena, arena_from_dict, load_arena
from host.navigate.planner import Plan, Settings, Unreachable, plan
from host.navigate.primitives import Library, build_library

__all__ = ["Arena", "Library", "Plan", "Settings", "Unreachable", "arena_from_dict",
           "build_library", "load_arena", "plan"]
