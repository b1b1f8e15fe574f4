"""The benchmarks still run (tiny sizes): a benchmark that rots is worse than none.

bench/ch3_cliff.py and bench/translate_eval.py take minutes at any size worth running and are
left to ``make bench`` and their own command lines. bench/soak.py runs its short mode (a
minute of faults against a fleet with the tests' tiny model) and must meet its targets;
bench/observability.py its quick mode, two fleets with the tiny model, every trace sampled, and
must have received spans of every service.
"""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow
BENCH = Path(__file__).resolve().parents[2] / "bench"


@pytest.mark.parametrize(
    ("script", "args", "expect"),
    [
        ("solve.py", ["--repeats", "1"], "ratio"),
        ("similarity.py", ["--pairs", "5"], "random pairs of H0"),
        ("step_cost.py", ["--steps", "40"], "decision us"),
        ("robot_sim.py", ["--actions", "5"], "real-time factor"),
        ("ch4_grid5.py", ["--rounds", "1", "--skip-missions"], "to learn"),
        (
            "ch4_grid5.py",
            ["--skip-basic", "--trainers", "1", "--missions", "2B"],
            "asks, right answers",
        ),
        ("knowledge_lookup.py", ["--entries", "300", "--queries", "20"], "ratio"),
        ("session_latency.py", ["--steps", "20"], "vs bare"),
        ("human_timing.py", ["--trainers", "1", "--pauses", "0.5"], "named, credited"),
    ],
)
def test_benchmark_runs(script: str, args: list[str], expect: str) -> None:
    assert expect in bench(script, args, timeout=300)


def bench(script: str, args: list[str], timeout: float) -> str:
    """What ``bench/<script> args`` printed; it must exit 0 (else its standard error says)."""
    done = subprocess.run(
        [sys.executable, str(BENCH / script), *args],
        capture_output=True,
        text=True,
        timeout=timeout,
        check=False,
    )
    assert done.returncode == 0, done.stderr
    return done.stdout


def test_the_soak_loses_no_feedback_and_executes_no_action_twice(tiny_model: Path) -> None:
    short = ["--minutes", "1", "--fault-every", "6", "--model", str(tiny_model)]
    table = bench("soak.py", short, timeout=600)

    def measured(name: str) -> int:
        found = re.search(rf"^\| {re.escape(name)} \| (\d+) \|", table, re.MULTILINE)
        assert found, table
        return int(found[1])

    assert measured("sessions completed (FINISHED within 120 s)") > 0, table
    assert measured("feedback acknowledged") > 0, table
    assert measured("feedback lost (acknowledged, not shown)") == 0, table
    assert measured("actions executed twice (one robot run, session, sequence)") == 0, table


def test_the_scale_benchmark_loses_nothing_when_a_learner_or_a_router_dies(
    tmp_path: Path, tiny_model: Path
) -> None:
    tiny = ["--sessions", "3,6", "--learners", "1,2", "--seconds", "2", "--failover-sessions", "6"]
    tiny += ["--router-sessions", "6", "--start-sessions", "3", "--starts", "4"]
    tiny += ["--model", str(tiny_model)]
    plot = tmp_path / "scale.svg"
    table = bench("learner_scale.py", [*tiny, "--plot", str(plot), "--var", str(tmp_path)], 600)
    assert plot.read_text().startswith("<svg"), table

    def measured(name: str) -> str:
        found = re.search(rf"^\| {re.escape(name)} \| ([\d.]+) \|", table, re.MULTILINE)
        assert found, table
        return found[1]

    assert measured("driven again") == measured("on the killed learner") != "0", table
    assert measured("commands sent twice") == "0", table
    assert measured("sessions that lost acknowledged feedback") == "0", table
    assert float(measured("seconds to the first command, max")) < 10, table
    routers = table.split("| router failover (")[1:]
    assert [run.split(")")[0] for run in routers] == [
        "SIGKILL of one of two routers",
        "SIGSTOP of one of two routers",
        "SIGSTOP of one of two routers, lease 3 s, open timeout 2 s",
    ], table
    for run in routers:
        assert "| sessions neither driven nor waiting for their trainer | 0 |" in run, table
        assert "| commands sent twice | 0 |" in run, table
        assert "| sessions that lost acknowledged feedback | 0 |" in run, table
    killed = re.search(r"unreachable, max \| ([\d.]+) \|", routers[0])
    assert killed and float(killed[1]) < 2, table  # its clients rejoin the other at once
    assert measured("StartTask calls timed") == "4", table
    assert float(measured("command to first action, p99 ms")) > 0, table  # each robot acted


def test_the_observability_benchmark_runs_and_receives_traces(tiny_model: Path) -> None:
    quick = ["--quick", "--sampled", "1", "--model", str(tiny_model)]
    table = bench("observability.py", quick, timeout=600)
    assert "ratio on/off" in table
    assert "(0 failed)" in table, table
    traced = re.search(r"in [\d,]+ traces, from (.*)$", table, re.MULTILINE)
    assert traced, table
    assert traced[1] == "knowledge, learner, robot-adapter, translator", table


def test_the_natural_commands_are_scored_by_kind(tiny_model: Path) -> None:
    table = bench("natural_commands.py", ["--checkpoint", str(tiny_model)], timeout=600)
    for kind in ("visit", "avoid_two", "stay_end", "every kind"):
        assert re.search(rf"^\| \**{kind}\** \| \d+ \| [\d.]+% ", table, re.MULTILINE), table
    assert re.search(r"^\| unknown_place \| \d+ \| ", table, re.MULTILINE), table


def test_the_demo_replay_compares_asking_with_restarts_only(tiny_model: Path) -> None:
    table = bench("instructions.py", ["--trainers", "1", "--checkpoint", str(tiny_model)], 600)
    assert re.search(r"^\| all rounds \| weighted, asks \(the service's\) \| \d/6 ", table, re.M)
    assert "restarts only / asking too" in table, table
