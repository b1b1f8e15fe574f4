"""Each of examples/ against a fleet the launcher started: the SDK as a user's script uses it."""

from __future__ import annotations

import os
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

from ling_tools.launcher import FleetPlan, Launcher, free_port, router

pytestmark = pytest.mark.slow
EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


@pytest.fixture(scope="module")
def plan(tiny_model: Path, tmp_path_factory: pytest.TempPathFactory) -> Iterator[FleetPlan]:
    var = tmp_path_factory.mktemp("examples")
    plan = FleetPlan(
        var=var,
        zenoh=f"tls/127.0.0.1:{free_port()}",
        ports={name: free_port() for name in ("translator", "knowledge", "learner")},
        robots=("kuri-1", "kuri-2"),
        body="grid",
        extra={
            "translator": {"LING_TRANSLATOR_CHECKPOINT": str(tiny_model)},
            "learner": {"LING_LEARNER_EPISODE_STEPS": "10"},
        },
    )
    plan.prepare()
    with router(plan) as bus:
        launcher = Launcher(var / "logs", bus, plan.credentials())
        try:
            for service in plan.services():
                launcher.start(service, timeout=120)
            yield plan
        finally:
            codes = launcher.stop()
    assert all(code == 0 for code in codes.values()), codes


def example(name: str, *args: str, environ: dict[str, str] | None = None) -> str:
    done = subprocess.run(
        [sys.executable, str(EXAMPLES / name), *args],
        env={**os.environ, **(environ or {})},
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
    )
    assert done.returncode == 0, done.stdout + done.stderr
    return done.stdout


def as_ann(plan: FleetPlan) -> dict[str, str]:
    """The variables that make an example call as trainer ann, on this machine's certificate."""
    return {"LING_PKI_DIR": str(plan.pki_dir), "LING_TOKEN": plan.token("ann")}


def test_translate(plan: FleetPlan) -> None:
    where = ("--translator", plan.address("translator"))
    out = example("translate.py", *where, "go to the oven", environ=as_ann(plan))
    assert out.startswith("model version 1 of checkpoint ") and "0 pairs learned since" in out
    assert "kind: UTTERANCE_KIND_INSTRUCTION" in out
    assert len(out.splitlines()) == 5  # the model, the kind and three formulas


def test_knowledge(plan: FleetPlan) -> None:
    bea = ("--other-token", plan.token("bea"))
    where = ("--knowledge", plan.address("knowledge"))
    out = example("knowledge.py", *where, *bea, environ=as_ann(plan))
    assert "(new)" in out and "-> G F (window & F fridge)" in out
    assert "now SCOPE_FLEET" in out and "another trainer sees it: True" in out
    assert "deleted" in out


def test_teach(plan: FleetPlan) -> None:
    where = ("--learner", plan.address("learner"))
    out = example("teach.py", *where, "kuri-1", "go to the fridge", environ=as_ann(plan))
    assert out.startswith("session kuri-1-") and out.count("\nstep ") == 3
    assert "learned: " in out and "learned: nothing" not in out


def test_robot(plan: FleetPlan) -> None:
    out = example("robot.py", "--zenoh", plan.zenoh, "--pki", str(plan.pki_dir), "kuri-2")
    assert "kuri-2 is in living_room, 4 x 5 cells" in out
    assert "placed at (0, 0)" in out and "UP: ACTION_STATUS_DONE, now at (0, 1)" in out
