"""What `ling status` and `ling top` read from an exposition: figures, rates, quantiles, and the
table, on literal texts as the services write them (no network)."""

from __future__ import annotations

import pytest

from ling_tools.fleet_status import (
    COLUMNS,
    Reading,
    duration,
    fleet_table,
    latency,
    parse,
    quantile,
    rate,
    row,
    table,
)

COMMON = """\
# HELP ling_service_info The service this process runs.
# TYPE ling_service_info gauge
ling_service_info{instance="host-7",service="%(service)s",version="0.1.0"} 1.0
# HELP process_start_time_seconds Start time of the process since unix epoch in seconds.
# TYPE process_start_time_seconds gauge
process_start_time_seconds 1000.0
"""

GRPC = """\
# HELP grpc_server_handled_total gRPC calls answered.
# TYPE grpc_server_handled_total counter
grpc_server_handled_total{grpc_code="OK",grpc_method="StartTask",grpc_service="ling.learner.v1.Learner"} %(ok)s
grpc_server_handled_total{grpc_code="NOT_FOUND",grpc_method="GetSession",grpc_service="ling.learner.v1.Learner"} 2.0
grpc_server_handled_total{grpc_code="OK",grpc_method="Check",grpc_service="grpc.health.v1.Health"} 50.0
# HELP grpc_server_handled_created gRPC calls answered.
# TYPE grpc_server_handled_created gauge
grpc_server_handled_created{grpc_code="OK",grpc_method="StartTask",grpc_service="ling.learner.v1.Learner"} 1000.5
"""  # noqa: E501 - exposition lines are as long as their labels

LEARNER = """\
# HELP learner_sessions Sessions this learner drives, by status.
# TYPE learner_sessions gauge
learner_sessions{status="running"} 2.0
learner_sessions{status="paused"} 0.0
learner_sessions{status="finished"} 1.0
# HELP learner_steps_total Actions the robots executed for sessions.
# TYPE learner_steps_total counter
learner_steps_total %(steps)s
# HELP learner_robots_present Robots whose liveliness token this learner hears.
# TYPE learner_robots_present gauge
learner_robots_present 2.0
"""

TRANSLATOR = """\
# HELP translator_translations_total Translations, by result.
# TYPE translator_translations_total counter
translator_translations_total{result="ok"} 8.0
translator_translations_total{result="unknown_place"} 2.0
# HELP translator_translate_seconds One translation.
# TYPE translator_translate_seconds histogram
translator_translate_seconds_bucket{le="0.001"} 0.0
translator_translate_seconds_bucket{le="0.01"} 4.0
translator_translate_seconds_bucket{le="0.1"} 8.0
translator_translate_seconds_bucket{le="+Inf"} 10.0
translator_translate_seconds_count 10.0
translator_translate_seconds_sum 0.9
# HELP translator_model_info The model served.
# TYPE translator_model_info gauge
translator_model_info{version="7"} 1.0
"""

KNOWLEDGE_EMPTY = """\
# HELP knowledge_entries Entries in the store.
# TYPE knowledge_entries gauge
knowledge_entries 0.0
# HELP knowledge_lookups_total Lookups, by result.
# TYPE knowledge_lookups_total counter
"""

ROBOT = """\
# HELP robot_adapter_actions_total Commands answered, by result.
# TYPE robot_adapter_actions_total counter
robot_adapter_actions_total{result="done"} 40.0
robot_adapter_actions_total{result="blocked"} 3.0
# HELP robot_adapter_real_time_factor Simulated seconds per wall second.
# TYPE robot_adapter_real_time_factor gauge
robot_adapter_real_time_factor 12.25
"""


def learner(steps: float, ok: float, at: float) -> Reading:
    text = COMMON % {"service": "learner"} + GRPC % {"ok": ok} + LEARNER % {"steps": steps}
    return parse(text, at)


def test_a_learner_row_names_version_uptime_calls_without_health_checks_and_figures() -> None:
    cells = row("learner", "host-7", learner(steps=120, ok=10, at=1192), None)
    assert dict(zip(COLUMNS, cells, strict=True)) == {
        "SERVICE": "learner",
        "INSTANCE": "host-7",
        "VERSION": "0.1.0",
        "UPTIME": "3m12s",
        "gRPC CALLS": "12",  # 10 OK and 2 NOT_FOUND; the 50 health checks left out
        "ERRORS": "2",
        "FIGURES": "sessions running 2, finished 1; steps 120; robots 2",
    }


def test_rates_come_from_two_readings_and_a_reset_counter_counts_from_zero() -> None:
    first, second = learner(steps=100, ok=10, at=1100), learner(steps=130, ok=16, at=1102)
    cells = row("learner", "host-7", second, first)
    assert cells[4] == "18 (3/s)"
    assert "steps 130 (15/s)" in cells[6]
    assert rate(second, learner(steps=4, ok=0, at=1104), "learner_steps_total") == 2.0
    assert rate(None, second, "learner_steps_total") is None
    assert rate(second, second, "learner_steps_total") is None  # no time between them


def test_a_translator_row_has_translations_the_median_and_the_model() -> None:
    reading = parse(COMMON % {"service": "translator"} + TRANSLATOR, 1000 + 2 * 3600 + 5 * 60)
    cells = row("translator", "host-7", reading, None)
    assert cells[3] == "2h05m"
    assert cells[4:6] == ["-", "-"]  # this exposition has no gRPC metrics at all
    assert cells[6] == "translations 10; p50 32.5ms; model 7"


def test_declared_but_empty_is_zero_and_absent_is_a_dash() -> None:
    knowledge = parse(COMMON % {"service": "knowledge"} + KNOWLEDGE_EMPTY, 1001)
    assert row("knowledge", "host-7", knowledge, None)[6] == "entries 0; lookups 0"
    bare = parse(COMMON % {"service": "knowledge"}, 1001)
    assert row("knowledge", "host-7", bare, None)[6] == "entries -; lookups -"
    learner_bare = parse(COMMON % {"service": "learner"}, 1001)
    assert row("learner", "host-7", learner_bare, None)[6] == "sessions -; steps -; robots -"


def test_knowledge_says_the_share_of_lookups_that_hit() -> None:
    text = KNOWLEDGE_EMPTY + 'knowledge_lookups_total{result="hit"} 3.0\n'
    text += 'knowledge_lookups_total{result="miss"} 1.0\n'
    reading = parse(COMMON % {"service": "knowledge"} + text, 1001)
    assert row("knowledge", "host-7", reading, None)[6] == "entries 0; lookups 4, 75% hit"


def test_a_robot_row_counts_actions_by_result_and_its_real_time_factor() -> None:
    reading = parse(COMMON % {"service": "robot-adapter"} + ROBOT, 1000 + 86400 + 3 * 3600)
    cells = row("robot-adapter", "kuri-1", reading, None)
    assert cells[1:4] == ["kuri-1", "0.1.0", "1d03h"]
    assert cells[6] == "actions done 40, blocked 3, timed out 0; real time 12.2x"
    idle = parse(COMMON % {"service": "robot-adapter"} + ROBOT.replace("12.25", "0.0"), 1001)
    assert row("robot-adapter", "kuri-1", idle, None)[6].endswith("real time -")  # nothing moved


def test_an_instance_that_did_not_answer_says_no_metrics() -> None:
    assert row("learner", "host-7", None, None) == ["learner", "host-7", *"----", "no metrics"]


def test_an_unknown_service_still_gets_version_and_uptime() -> None:
    cells = row("router", "r1", parse(COMMON % {"service": "router"}, 1030), None)
    assert cells[2:4] == ["0.1.0", "30s"] and cells[6] == ""


@pytest.mark.parametrize(
    ("q", "expected"),
    [
        (0.5, 0.01 + (0.1 - 0.01) * 1 / 4),  # rank 5 of 10: 4 below 0.01, 4 more up to 0.1
        (0.25, 0.001 + (0.01 - 0.001) * 2.5 / 4),  # inside (0.001, 0.01]
        (0.7, 0.01 + (0.1 - 0.01) * 3 / 4),
        (0.95, 0.1),  # in +Inf: the highest finite bound
    ],
)
def test_quantiles_interpolate_within_their_bucket(q: float, expected: float) -> None:
    buckets = parse(TRANSLATOR, 0).buckets("translator_translate_seconds")
    assert quantile(q, buckets) == pytest.approx(expected)


def test_no_observations_no_quantile() -> None:
    assert quantile(0.5, []) is None
    assert quantile(0.5, [(0.1, 0.0), (float("inf"), 0.0)]) is None


def test_text_that_is_no_exposition_is_a_value_error() -> None:
    with pytest.raises(ValueError):
        parse('this is {not" metrics', 0)


@pytest.mark.parametrize(
    ("seconds", "text"),
    [
        (0, "0s"),
        (59.9, "59s"),
        (60, "1m00s"),
        (192, "3m12s"),
        (3600, "1h00m"),
        (7500, "2h05m"),
        (86400 * 3 + 3600 * 4 + 59, "3d04h"),
        (-5, "0s"),  # a clock a little behind the process's
    ],
)
def test_durations_read_as_a_person_says_them(seconds: float, text: str) -> None:
    assert duration(seconds) == text


def test_latencies_in_milliseconds_below_a_second() -> None:
    assert [latency(s) for s in (0.0041, 0.25, 1.5, None)] == ["4.1ms", "250ms", "1.5s", "-"]


def test_the_table_aligns_columns_and_leaves_the_figures_as_they_are() -> None:
    lines = table(
        [
            ["learner", "host-7", "0.1.0", "3m12s", "12", "2", "steps 120"],
            ["robot-adapter", "kuri-1", "0.1.0", "1h00m", "-", "-", ""],
        ]
    ).splitlines()
    assert len(lines) == 3 and lines[0].split() == [*COLUMNS[:4], "gRPC", "CALLS", *COLUMNS[5:]]
    assert [line.index("0.1.0") for line in lines[1:]] == [lines[0].index("VERSION")] * 2
    assert lines[1].endswith("steps 120") and lines[2].endswith("-")  # no trailing blanks


def test_the_fleet_table_has_a_row_per_token_rates_where_there_was_a_reading_before() -> None:
    first, second = learner(steps=100, ok=10, at=1100), learner(steps=130, ok=16, at=1102)
    text = fleet_table(
        {"learner/host-7": second, "robot-adapter/kuri-1": None},
        {"learner/host-7": first},
    )
    header, learner_line, robot_line = text.splitlines()
    assert header.startswith("SERVICE ")
    assert learner_line.startswith("learner ") and "steps 130 (15/s)" in learner_line
    assert robot_line.split()[:2] == ["robot-adapter", "kuri-1"]
    assert robot_line.endswith("no metrics")
    assert "(15/s)" not in fleet_table({"learner/host-7": second})  # ling status: no rates
