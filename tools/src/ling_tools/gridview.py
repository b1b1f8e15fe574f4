"""A grid as text, for a terminal: the propositions' initials, the robot, and its trail.

+---+---+---+---+
| o | w | w |   |      y = 4 at the top, as in the seed's figures
| o | t |   |   |
|   |   |   |   |
|   |   | . |   |
| f |   | . | @ |
+---+---+---+---+
"""

from __future__ import annotations

from collections.abc import Iterable

from ling.env import Cell, Environment


def render(env: Environment, robot: Cell | None, trail: Iterable[Cell] = ()) -> str:
    marks: dict[Cell, str] = {}
    for name, cells in sorted(env.propositions.items()):
        for cell in cells:
            marks[cell] = marks.get(cell, "") + name[0]
    visited = set(trail)
    border = "+" + "---+" * env.width
    rows = [border]
    for y in reversed(range(env.height)):
        row: list[str] = []
        for x in range(env.width):
            cell = (x, y)
            if cell == robot:
                mark = "@" + marks.get(cell, "")
            else:
                mark = marks.get(cell) or ("." if cell in visited else "")
            row.append(f"{mark[:3]:^3}")
        rows.append("|" + "|".join(row) + "|")
    rows.append(border)
    legend = ", ".join(f"{name[0]} {name}" for name in sorted(env.propositions))
    return "\n".join(rows) + f"\n@ robot, . trail; {legend}"
