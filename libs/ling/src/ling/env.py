"""Grid environments (docs/design.md, Environments): cells, propositions, actions and moves.

Coordinates are (x, y), x to the right, y up, origin bottom-left. A move off the grid leaves the
robot where it is. Environments are immutable and hashable so that solved formulas can be cached
per environment.
"""

from __future__ import annotations

import enum
import json
import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from types import MappingProxyType
from typing import Any

import numpy as np

from ling.gltl.parser import PROPOSITION

Cell = tuple[int, int]
Label = frozenset[str]

#: Continuation probability of F, G and U when neither the formula nor the environment says.
DEFAULT_CONTINUATION = 0.95
MAX_CELLS = 10_000


class Action(enum.IntEnum):
    """Grid actions; the value is the index used in arrays of per-action quantities."""

    UP = 0
    RIGHT = 1
    DOWN = 2
    LEFT = 3
    STAY = 4

    @property
    def delta(self) -> Cell:
        return _DELTAS[self]


_DELTAS: dict[Action, Cell] = {
    Action.UP: (0, 1),
    Action.RIGHT: (1, 0),
    Action.DOWN: (0, -1),
    Action.LEFT: (-1, 0),
    Action.STAY: (0, 0),
}
ACTIONS: tuple[Action, ...] = tuple(Action)


class EnvironmentSpecError(ValueError):
    """An environment description is invalid."""


@dataclass(frozen=True, eq=False)
class Environment:
    """A grid world whose cells make propositions true.

    ``propositions`` maps each proposition to the cells where it holds. ``rewards`` and
    ``terminals`` serve the reward-based learners of chapter 3 (``cliff``); the GLTL machinery
    ignores them. ``continuation`` is the default continuation probability of F, G and U.
    """

    name: str
    width: int
    height: int
    propositions: Mapping[str, frozenset[Cell]]
    cell_size: tuple[float, float] = (1.0, 1.0)
    continuation: float = DEFAULT_CONTINUATION
    rewards: Mapping[Cell, float] = field(default_factory=dict)
    terminals: frozenset[Cell] = frozenset()
    start: Cell | None = None

    def __post_init__(self) -> None:
        _validate(self)
        # Read-only copies: environments are shared between caches and threads.
        object.__setattr__(self, "propositions", MappingProxyType(dict(self.propositions)))
        object.__setattr__(self, "rewards", MappingProxyType(dict(self.rewards)))

    def __hash__(self) -> int:
        return hash(self.key)

    def __eq__(self, other: object) -> bool:
        return isinstance(other, Environment) and self.key == other.key

    @cached_property
    def key(self) -> tuple[Any, ...]:
        return (
            self.name,
            self.width,
            self.height,
            tuple(sorted((p, tuple(sorted(c))) for p, c in self.propositions.items())),
            self.cell_size,
            self.continuation,
            tuple(sorted(self.rewards.items())),
            tuple(sorted(self.terminals)),
            self.start,
        )

    @cached_property
    def cells(self) -> tuple[Cell, ...]:
        """All cells, row by row from the bottom; a cell's position here is its index."""
        return tuple((x, y) for y in range(self.height) for x in range(self.width))

    def index(self, cell: Cell) -> int:
        self.check_cell(cell)
        return cell[1] * self.width + cell[0]

    def check_cell(self, cell: Cell) -> None:
        x, y = cell
        if not (0 <= x < self.width and 0 <= y < self.height):
            raise EnvironmentSpecError(
                f"cell {cell} is outside the {self.width} x {self.height} grid of {self.name!r}"
            )

    def label(self, cell: Cell) -> Label:
        """The propositions true in a cell."""
        return frozenset(p for p, cells in self.propositions.items() if cell in cells)

    @cached_property
    def labels(self) -> tuple[Label, ...]:
        """The distinct labels of the environment, in a fixed order."""
        return tuple(sorted(set(map(self.label, self.cells)), key=lambda lab: sorted(lab)))

    @cached_property
    def label_index(self) -> np.ndarray:
        """For each cell index, the index of its label in ``labels``."""
        where = {lab: i for i, lab in enumerate(self.labels)}
        return np.array([where[self.label(c)] for c in self.cells], dtype=np.intp)

    def move(self, cell: Cell, action: Action) -> Cell:
        dx, dy = action.delta
        x, y = cell[0] + dx, cell[1] + dy
        return (x, y) if 0 <= x < self.width and 0 <= y < self.height else cell

    @cached_property
    def successor(self) -> np.ndarray:
        """``successor[a, c]``: index of the cell reached by action a from cell index c."""
        return np.array(
            [[self.index(self.move(c, a)) for c in self.cells] for a in ACTIONS], dtype=np.intp
        )

    def center(self, cell: Cell) -> tuple[float, float]:
        """The cell's centre in metres, for the simulated robot."""
        return ((cell[0] + 0.5) * self.cell_size[0], (cell[1] + 0.5) * self.cell_size[1])


def _validate(env: Environment) -> None:
    problems: list[str] = []
    if not isinstance(env.name, str) or not env.name:
        problems.append("name must be a non-empty string")
    for attr in ("width", "height"):
        value = getattr(env, attr)
        if not isinstance(value, int) or isinstance(value, bool) or value < 1:
            problems.append(f"{attr} must be a positive integer, not {value!r}")
    if problems:
        raise EnvironmentSpecError(f"environment {env.name!r}: " + "; ".join(problems))
    if env.width * env.height > MAX_CELLS:
        problems.append(f"{env.width * env.height} cells exceed the limit of {MAX_CELLS}")
    if not 0.0 < env.continuation < 1.0:
        problems.append(f"continuation {env.continuation!r} must lie in (0, 1)")
    if len(env.cell_size) != 2 or not all(math.isfinite(s) and s > 0 for s in env.cell_size):
        problems.append(f"cell_size {env.cell_size!r} must be two positive lengths in metres")
    if not env.propositions:
        problems.append("at least one proposition is needed")
    for name, cells in env.propositions.items():
        if not isinstance(name, str) or not PROPOSITION.fullmatch(name) or name in _RESERVED:
            problems.append(f"{name!r} is not a valid proposition name (lowercase, digits, _)")
        if not cells:
            problems.append(f"proposition {name!r} holds in no cell")
        problems.extend(_cell_problems(env, f"proposition {name!r}", cells))
    problems.extend(_cell_problems(env, "rewards", env.rewards.keys()))
    problems.extend(_cell_problems(env, "terminals", env.terminals))
    if env.start is not None:
        problems.extend(_cell_problems(env, "start", [env.start]))
    if problems:
        raise EnvironmentSpecError(f"environment {env.name!r}: " + "; ".join(problems))


_RESERVED = frozenset({"true", "false"})


def _cell_problems(env: Environment, what: str, cells: Iterable[Cell]) -> list[str]:
    bad = [c for c in cells if not (0 <= c[0] < env.width and 0 <= c[1] < env.height)]
    return [f"{what}: cells {bad} lie outside the {env.width} x {env.height} grid"] if bad else []


def _cells(*cells: Cell) -> frozenset[Cell]:
    return frozenset(cells)


LIVING_ROOM = Environment(
    name="living_room",
    width=4,
    height=5,
    cell_size=(0.44, 0.61),
    propositions={
        "fridge": _cells((0, 0)),
        "charger": _cells((3, 0)),
        "oven": _cells((0, 3), (0, 4)),
        "table": _cells((1, 3)),
        "window": _cells((1, 4), (2, 4)),
    },
)

GRID5 = Environment(
    name="grid5",
    width=5,
    height=5,
    propositions={
        "table": _cells((1, 3)),
        "chair": _cells((2, 1)),
        "charger": _cells((4, 0)),
        "fridge": _cells((4, 4)),
    },
)

CLIFF = Environment(
    name="cliff",
    width=8,
    height=5,
    propositions={
        "start": _cells((0, 0)),
        "goal": _cells((7, 0)),
        "cliff": frozenset((x, 0) for x in range(1, 7)),
    },
    rewards={(7, 0): 5.0, **{(x, 0): -1.0 for x in range(1, 7)}},
    terminals=_cells((7, 0)),
    start=(0, 0),
)

BUILTIN: dict[str, Environment] = {env.name: env for env in (LIVING_ROOM, GRID5, CLIFF)}


def environment(name_or_path: str | Path) -> Environment:
    """A built-in environment by name, or one described in a JSON file."""
    if str(name_or_path) in BUILTIN:
        return BUILTIN[str(name_or_path)]
    path = Path(name_or_path)
    if not path.is_file():
        known = ", ".join(sorted(BUILTIN))
        raise EnvironmentSpecError(
            f"no environment {str(name_or_path)!r}: not one of {known}, nor a JSON file"
        )
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise EnvironmentSpecError(f"cannot read environment file {path}: {exc}") from None
    return from_dict(data)


def from_dict(data: Any) -> Environment:
    """Build an environment from its JSON form (the inverse of ``to_dict``)."""
    if not isinstance(data, dict):
        raise EnvironmentSpecError("an environment description must be a JSON object")
    allowed = {
        "name",
        "width",
        "height",
        "cell_size",
        "continuation",
        "propositions",
        "rewards",
        "terminals",
        "start",
    }
    unknown = set(data) - allowed
    if unknown:
        raise EnvironmentSpecError(f"unknown environment fields: {sorted(unknown)}")
    missing = {"name", "width", "height", "propositions"} - set(data)
    if missing:
        raise EnvironmentSpecError(f"missing environment fields: {sorted(missing)}")
    try:
        propositions = {
            str(p): frozenset(_cell(c) for c in cells)
            for p, cells in dict(data["propositions"]).items()
        }
        rewards = {_cell(r["cell"]): float(r["reward"]) for r in data.get("rewards", [])}
        return Environment(
            name=data["name"],
            width=data["width"],
            height=data["height"],
            cell_size=tuple(float(s) for s in data.get("cell_size", (1.0, 1.0))),  # type: ignore[arg-type]
            continuation=float(data.get("continuation", DEFAULT_CONTINUATION)),
            propositions=propositions,
            rewards=rewards,
            terminals=frozenset(_cell(c) for c in data.get("terminals", [])),
            start=_cell(data["start"]) if data.get("start") is not None else None,
        )
    except (TypeError, ValueError, KeyError) as exc:
        if isinstance(exc, EnvironmentSpecError):
            raise
        raise EnvironmentSpecError(f"malformed environment description: {exc}") from None


def to_dict(env: Environment) -> dict[str, Any]:
    return {
        "name": env.name,
        "width": env.width,
        "height": env.height,
        "cell_size": list(env.cell_size),
        "continuation": env.continuation,
        "propositions": {p: sorted(map(list, c)) for p, c in sorted(env.propositions.items())},
        "rewards": [{"cell": list(c), "reward": r} for c, r in sorted(env.rewards.items())],
        "terminals": sorted(map(list, env.terminals)),
        "start": list(env.start) if env.start is not None else None,
    }


def _cell(value: Any) -> Cell:
    if (
        not isinstance(value, (list, tuple))
        or len(value) != 2
        or not all(isinstance(v, int) and not isinstance(v, bool) for v in value)
    ):
        raise EnvironmentSpecError(f"a cell is a pair of integers [x, y], not {value!r}")
    return (value[0], value[1])
