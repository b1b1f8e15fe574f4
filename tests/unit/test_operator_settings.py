"""The `ling` command's settings: typed like the services', read once, a bad one is exit 2."""

from __future__ import annotations

import subprocess
import sys
from collections.abc import Callable, Iterator

import pytest

from ling.settings import SettingsError
from ling_tools import cli


@pytest.fixture
def fresh(
    ling_env: Callable[..., None], monkeypatch: pytest.MonkeyPatch
) -> Iterator[pytest.MonkeyPatch]:
    """No LING_ variable of the caller's shell, and settings read anew."""
    cli.operator.cache_clear()
    yield monkeypatch
    cli.operator.cache_clear()


def test_defaults_are_the_local_fleet_and_the_tokens_trainer(fresh: pytest.MonkeyPatch) -> None:
    fresh.setenv("USER", "dana")
    settings = cli.operator()
    assert settings.learner_address == "127.0.0.1:50053"
    assert settings.acting() == ("", "")  # secure: the trainer and fleet are the token's
    with pytest.raises(SettingsError, match="LING_TOKEN"):
        settings.bearer()
    fresh.setenv("LING_TOKEN", "abc")
    cli.operator.cache_clear()
    assert cli.operator().bearer() == "abc"


def test_an_insecure_fleet_takes_the_user_and_home(fresh: pytest.MonkeyPatch) -> None:
    fresh.setenv("USER", "dana")
    fresh.setenv("LING_INSECURE", "true")
    settings = cli.operator()
    assert settings.acting() == ("dana", "home") and settings.bearer() is None
    assert settings.credentials is None


def test_the_variables_override_and_reach_the_commands(fresh: pytest.MonkeyPatch) -> None:
    fresh.setenv("LING_TRAINER", "alice")
    fresh.setenv("LING_FLEET", "lab")
    args = cli.parser(cli.operator()).parse_args(["knowledge", "list"])
    assert (args.trainer, args.fleet) == ("alice", "lab")


@pytest.mark.parametrize(
    ("name", "value"),
    [("LING_LEARNER_ADDRESS", "nowhere"), ("LING_FLEET", "a/b"), ("LING_ZENOH_CONECT", "x")],
)
def test_a_bad_setting_stops_the_command_naming_it(
    fresh: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str], name: str, value: str
) -> None:
    fresh.setenv(name, value)
    assert cli.main(["status"]) == 2
    assert name in capsys.readouterr().err


def test_feedback_from_the_command_line_says_how_long_ago_the_trainer_pressed_enter() -> None:
    """``ling good`` dates its feedback by its own start: its imports alone take a while."""
    script = "from ling_tools import cli; print(cli.age())"
    done = subprocess.run(
        [sys.executable, "-c", script], capture_output=True, text=True, check=True
    )
    assert 0 < float(done.stdout) <= 60
    assert 0 <= cli.age() <= 60  # this process is older than a minute by now, perhaps: capped


@pytest.mark.parametrize("text", ["nan", "-1", "inf", "1e300"])
def test_a_number_of_seconds_on_the_command_line_is_checked(text: str) -> None:
    with pytest.raises(SystemExit) as caught:
        cli.parser(cli.operator()).parse_args(["teach", "kuri-1", "go", "--reaction", "0", text])
    assert caught.value.code == 2
