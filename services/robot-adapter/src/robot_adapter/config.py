"""The robot adapter's settings (``LING_*``; ``python -m robot_adapter --help`` lists them)."""

from __future__ import annotations

from typing import Annotated, ClassVar, Literal

from pydantic import Field, PlainValidator, ValidationInfo, field_validator
from pydantic_settings import NoDecode

from ling.env import BUILTIN, Cell, Environment, environment
from ling.security import pki
from ling.settings import Identifier, ServiceSettings, allowed


def _environment(value: object) -> Environment:
    return value if isinstance(value, Environment) else environment(str(value))


class RobotAdapterSettings(ServiceSettings):
    SERVICE: ClassVar[str] = "robot-adapter"

    robot_id: Identifier = Field(
        default="kuri-1",
        description="the robot's id",
    )
    fleet: Identifier = Field(
        default="home", description="the fleet the robot belongs to: whose trainers teach it"
    )
    environment: Annotated[Environment, PlainValidator(_environment), NoDecode] = Field(
        default="living_room",  # validated into an Environment
        validate_default=True,
        description="the environment: a built-in name or a JSON file",
        json_schema_extra=allowed(f"{', '.join(sorted(BUILTIN))} or an environment JSON file"),
    )
    robot_body: Literal["pybullet", "grid"] = Field(
        default="pybullet", description="pybullet (simulated Kuri) or grid (no physics)"
    )
    start_cell: Annotated[Cell | None, NoDecode] = Field(
        default=None,
        description="start cell; unset: the environment's start, else 0,0",
        json_schema_extra=allowed("x,y inside the environment"),
    )
    real_time_factor: float = Field(
        default=0.0, ge=0, description="1 real time, 2 twice as fast, 0 as fast as possible"
    )
    state_period: float = Field(default=1.0, gt=0, description="seconds between unsolicited states")
    queue_limit: int = Field(
        default=16, ge=1, description="commands that may wait while the robot moves"
    )

    @field_validator("start_cell", mode="before")
    @classmethod
    def _cell(cls, value: object) -> object:
        if isinstance(value, str):
            try:
                x, y = (int(v) for v in value.split(","))
            except ValueError:
                raise ValueError("must be x,y") from None
            return (x, y)
        return value

    @field_validator("start_cell")
    @classmethod
    def _inside(cls, cell: Cell | None, info: ValidationInfo) -> Cell | None:
        env = info.data.get("environment")
        if cell is not None and isinstance(env, Environment):
            env.check_cell(cell)
        return cell

    @property
    def start(self) -> Cell:
        return self.start_cell or self.environment.start or (0, 0)

    @property
    def instance(self) -> str:
        return self.robot_id

    @property
    def identity(self) -> str:
        """``robot-adapter/<robot_id>``: the router lets this certificate speak for this robot
        only (``ling.security.acl``)."""
        return pki.robot_identity(self.robot_id)

    @property
    def log_fields(self) -> dict[str, str]:
        return {"robot_id": self.robot_id}
