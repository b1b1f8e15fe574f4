"""``ling``: the operator's command line for a LING fleet.

    ling up                         start every service on this machine (Ctrl-C, SIGTERM or
                                    SIGHUP stops them; they die with it if it is killed)
    ling teach ROBOT "COMMAND"      start teaching a robot a task
    ling say ROBOT "TEXT"           spoken feedback: praise, blame or an instruction
    ling good ROBOT / ling bad ROBOT    +1 / -1
    ling finish ROBOT               the finish signal
    ling yes ROBOT / ling no ROBOT  answer the question the robot asked at the finish signal
    ling replace ROBOT X Y          pick the robot up and put it in cell (X, Y)
    ling watch ROBOT                the robot's session live: grid, steps, hypotheses
    ling knowledge list|share|revoke|confirm    the Learned Knowledge a trainer can see,
                                    who taught it where and when, and who confirmed it
    ling status                     which services and robots are up; per instance its
                                    version, uptime, gRPC calls and key figures
    ling top                        the same table live, with rates (ling status --watch)
    ling demo                       the full teaching demo (what `make demo` runs)
    ling gltl solve|hypotheses|demo the GLTL core alone: policies, first hypotheses, examples

A robot is named by its id; the commands act on its latest session. Where the services are:
LING_LEARNER_ADDRESS, LING_KNOWLEDGE_ADDRESS and LING_TRANSLATOR_ADDRESS (by default the ports
of `ling up` on 127.0.0.1: 50053, 50052, 50051), and the bus LING_ZENOH_CONNECT
(tls/127.0.0.1:7447, where `ling up` listens; tcp/ when insecure), or a Zenoh config file as
the services take it (LING_ZENOH_CONFIG). Calls and the bus go over mutual TLS with this
machine's certificate (``operator`` in LING_PKI_DIR, var/pki by default, or
LING_TLS_CA/CERT/KEY) as the trainer of LING_TOKEN (or LING_TOKEN_FILE): the trainer and fleet
are the token's. Only on a fleet run with
LING_INSECURE=true is the trainer LING_TRAINER, else $USER, and the fleet LING_FLEET (home). A
bad value of any of them stops the command with exit status 2.

    ling certs init|issue|rotate|list   the fleet's development CA and certificates
    ling token issue TRAINER        a trainer's token, signed with the fleet's key
"""

from __future__ import annotations

import argparse
import contextlib
import functools
import os
import signal
import sys
import threading
import time
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from datetime import UTC, timedelta
from pathlib import Path
from types import FrameType
from typing import TypeVar

import grpc
import zenoh
from google.protobuf.timestamp_pb2 import Timestamp
from pydantic import Field

from ling.bus import PREFIX, BusConfig, action_from_proto, ask, metrics_key, open_session
from ling.healthcheck import Alive, grpc_problem
from ling.knowledge.v1 import knowledge_pb2
from ling.learner.v1 import learner_pb2
from ling.limits import MAX_FEEDBACK_AGE, MAX_NAME
from ling.settings import Address, Identifier, SecureSettings, SettingsError, load
from ling_client import (
    ChannelSettings,
    KnowledgeClient,
    LearnerClient,
    RobotClient,
    RobotRefused,
    RobotUnreachable,
    addresses,
)
from ling_tools import certs, gltl
from ling_tools.fleet_status import LEGEND, Reading, fleet_table, parse
from ling_tools.gridview import render
from ling_tools.launcher import (
    DEFAULT_PORTS,
    DEFAULT_ZENOH,
    INSECURE_ZENOH,
    OPERATOR,
    FleetPlan,
    Launcher,
    LaunchError,
    router,
)


class OperatorSettings(SecureSettings):
    """What ``ling`` reads: where the services and the bus are, its credentials, and whose
    token it calls with."""

    learner_address: Address = Field(default=addresses.LEARNER, description="the learner")
    knowledge_address: Address = Field(default=addresses.KNOWLEDGE, description="knowledge")
    translator_address: Address = Field(default=addresses.TRANSLATOR, description="the translator")
    token: str | None = Field(  # repr=False: a secret, never in a repr or a traceback
        default=None,
        repr=False,
        description="the trainer's token (ling token issue); the trainer it names",
    )
    token_file: Path | None = Field(default=None, description="a file holding the token")
    trainer: str | None = Field(
        default=None,
        min_length=1,
        max_length=MAX_NAME,
        description="with a token: another trainer, for an admin acting for them; insecure "
        "fleet: who teaches (default $USER)",
    )
    fleet: Identifier | None = Field(
        default=None,
        description="with a token: the token's fleet; insecure fleet: the fleet (default home)",
    )

    @property
    def identity(self) -> str:
        return OPERATOR

    def bearer(self) -> str | None:
        """The token the calls carry; None on an insecure fleet, SettingsError if none is set."""
        if self.insecure:
            return None
        if self.token is not None:
            return self.token
        if self.token_file is None:
            raise SettingsError(
                "a trainer's call needs a token: set LING_TOKEN or LING_TOKEN_FILE "
                "(`ling token issue NAME` on the machine that holds the fleet's key)"
            )
        try:
            return self.token_file.read_text().strip()
        except OSError as exc:
            raise SettingsError(f"LING_TOKEN_FILE={self.token_file}: {exc.strerror}") from None

    def acting(self) -> tuple[str, str]:
        """The trainer and fleet requests name: empty (the token's) unless set; an insecure
        fleet's defaults otherwise."""
        if not self.insecure:
            return self.trainer or "", self.fleet or ""
        return self.trainer or os.environ.get("USER") or "trainer", self.fleet or "home"

    def channel(self) -> ChannelSettings:
        """How ``ling`` calls a service: mutual TLS as this machine, as the token's trainer."""
        return ChannelSettings.secured(self.credentials, self.bearer())


@functools.cache
def operator() -> OperatorSettings:
    """The settings, read once; SettingsError names a bad variable (``main`` exits 2)."""
    return load(OperatorSettings)


def bus() -> BusConfig:
    config = operator().zenoh
    if config.connect or config.listen:
        return config
    return BusConfig(connect=(INSECURE_ZENOH if operator().insecure else DEFAULT_ZENOH,))


def learner() -> LearnerClient:
    return LearnerClient(operator().learner_address, operator().channel())


def describe(session: learner_pb2.Session, hypotheses: int = 5) -> str:
    status = learner_pb2.SessionStatus.Name(session.status).removeprefix("SESSION_STATUS_")
    lines = [
        f"session {session.session_id}: robot {session.robot_id} learning {session.command!r}",
        f"  {status.lower()}, round {session.round}, episode {session.episode}, step "
        f"{session.step}, at ({session.cell.x}, {session.cell.y}), "
        f"{session.feedback_count} feedback signals, ambiguity {session.ambiguity:.0%}",
    ]
    if session.problem:
        lines.append(f"  problem: {session.problem}")
    if session.HasField("question"):
        lines.append(f"  robot asks: {session.question.text} (ling yes|no {session.robot_id})")
    elif session.remark:
        lines.append(f"  robot: {session.remark}")
    if session.learned:
        lines.append("  learned: " + " | ".join(session.learned))
    for h in session.hypotheses[:hypotheses]:
        source = learner_pb2.HypothesisSource.Name(h.source).removeprefix("HYPOTHESIS_SOURCE_")
        lines.append(f"  {h.weight:6.3f}  {h.formula}  ({source.lower()})")
    return "\n".join(lines)


# --- commands ------------------------------------------------------------------------------


#: When this module was loaded (its imports take most of a second): what ``age`` falls back on.
LOADED = time.monotonic()
#: What stops `ling up`: Ctrl-C, a service manager's SIGTERM, the terminal closing (SIGHUP).
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)


def _interrupt(signum: int, _: FrameType | None) -> None:
    raise KeyboardInterrupt(signal.Signals(signum).name)


def cmd_up(args: argparse.Namespace) -> int:
    ports = dict(zip(("translator", "knowledge", "learner"), args.ports, strict=True))
    insecure = args.insecure or operator().insecure
    plan = FleetPlan(
        var=Path(args.var),
        zenoh=args.zenoh or (INSECURE_ZENOH if insecure else DEFAULT_ZENOH),
        ports=ports,
        robots=tuple(args.robots.split(",")),
        environment=args.environment,
        body=args.body,
        insecure=insecure,
    )
    try:
        held = plan.claim()  # before the PKI is made: another fleet's launcher may be making it
    except LaunchError as exc:
        print(f"ling up: {exc}", file=sys.stderr)
        return 1
    for signum in STOP_SIGNALS[1:]:
        signal.signal(signum, _interrupt)
    try:
        return up(plan, Path(args.var) / "logs", args.timeout)
    finally:
        held.release()


def up(plan: FleetPlan, logs: Path, timeout: float) -> int:
    """Start the plan's fleet, run it until a stop signal, stop it in order."""
    issued = plan.prepare()
    if plan.insecure:
        print("INSECURE: plaintext gRPC and Zenoh, and nobody is authenticated", flush=True)
    elif issued:
        print(f"development certificates made in {plan.pki_dir}: {', '.join(issued)}")
    with router(plan) as session:
        launcher = Launcher(logs, session, plan.credentials())
        try:
            for service in plan.services():
                print(f"starting {service.name} (log: {logs / service.log_name})", flush=True)
                launcher.start(service, timeout=timeout, progress=print)
            print(f"every service is up; the bus is {plan.zenoh}. Ctrl-C stops them all.")
            first = plan.robots[0]
            if not plan.insecure:
                print(
                    f"as a trainer: export LING_PKI_DIR={plan.pki_dir} "
                    f'LING_TOKEN="$(ling token issue $USER)"'
                )
            print(f'try: ling teach {first} "go to the window" && ling watch {first}', flush=True)
            threading.Event().wait()
        except LaunchError as exc:
            print(f"ling up: {exc}", file=sys.stderr)
            return 1
        except KeyboardInterrupt as stop:
            with contextlib.suppress(OSError):  # after SIGHUP the terminal may be gone
                print(f"\nstopping ({stop or 'SIGINT'})", flush=True)
        finally:
            for signum in STOP_SIGNALS:  # a second signal must not cut the ordered stop short
                signal.signal(signum, signal.SIG_IGN)
            codes = launcher.stop()
            with contextlib.suppress(OSError):
                for name, code in codes.items():
                    print(f"  {name} exited with {code}", flush=True)
    return 0


def cmd_teach(args: argparse.Namespace) -> int:
    request = learner_pb2.StartTaskRequest(
        robot_id=args.robot,
        command=args.command,
        trainer=args.trainer,
        share=args.share,
        training_mode=not args.execute,
        praise_examples=args.praise,
        blame_examples=args.blame,
    )
    if args.step_seconds is not None:
        request.step_pause.FromTimedelta(timedelta(seconds=args.step_seconds))
    if args.reaction is not None:
        low, high = args.reaction
        request.reaction.min.FromTimedelta(timedelta(seconds=low))
        request.reaction.max.FromTimedelta(timedelta(seconds=high))
    with learner() as client:
        print(describe(client.start_task(request)))
    return 0


def feedback(robot: str, value: float | None = None, text: str | None = None) -> int:
    """Feedback dated when the trainer pressed Enter: this command took most of a second to
    start, long enough for the robot to show its next step (``learner.reaction``)."""
    with learner() as client:
        session = client.get_session(robot_id=robot)
        print(describe(client.feedback(session.session_id, value=value, text=text, age=age())))
    return 0


def age() -> float:
    """Seconds since this process started, by Linux's /proc on the boot clock; elsewhere, or
    where that reads oddly (a container's virtualised clocks), since this module loaded; at
    most MAX_FEEDBACK_AGE (a process that lived longer was not started by the judgement)."""
    try:
        # the fields after the command's name, the 22nd of all (starttime) among them
        fields = Path("/proc/self/stat").read_text().rsplit(")", 1)[1].split()
        since = time.clock_gettime(time.CLOCK_BOOTTIME) - int(fields[19]) / os.sysconf("SC_CLK_TCK")
    except (OSError, ValueError, IndexError, AttributeError):
        since = -1.0
    if since < 0:
        since = time.monotonic() - LOADED
    return min(since, MAX_FEEDBACK_AGE)


def cmd_value(args: argparse.Namespace, value: float) -> int:
    return feedback(args.robot, value=value)


def cmd_finish(args: argparse.Namespace) -> int:
    with learner() as client:
        print(describe(client.finish(client.get_session(robot_id=args.robot).session_id)))
    return 0


def cmd_answer(args: argparse.Namespace, yes: bool) -> int:
    with learner() as client:
        session = client.get_session(robot_id=args.robot)
        print(describe(client.answer(session.session_id, yes)))
    return 0


def cmd_replace(args: argparse.Namespace) -> int:
    with learner() as client:
        session = client.get_session(robot_id=args.robot)
        print(describe(client.replace(session.session_id, (args.x, args.y))))
    return 0


def cmd_watch(args: argparse.Namespace) -> int:
    with learner() as client:
        return watch(client, args.robot, args.plain)


def watch(client: LearnerClient, robot: str, plain: bool) -> int:
    session = client.get_session(robot_id=robot)
    try:
        with (
            open_session(bus(), operator().credentials) as zsession,
            RobotClient(zsession, robot) as robot_client,
        ):
            env = robot_client.environment()
    except (RobotUnreachable, RobotRefused) as exc:
        print(f"ling watch: {exc}", file=sys.stderr)
        return 1
    trail: list[tuple[int, int]] = []
    last = ""
    stream = client.watch_session(session.session_id)
    try:
        for event in stream:
            if event.HasField("step"):
                step = event.step
                action = action_from_proto(step.action)
                trail.append((step.cell.x, step.cell.y))
                last = (
                    f"step {step.step}: {action.name if action else '?'} from "
                    f"({step.cell.x}, {step.cell.y}), vote share {step.vote_share:.2f}"
                )
                continue
            current = event.session
            if plain:
                print(describe(current), last, sep="\n", flush=True)
            else:
                cell = (current.cell.x, current.cell.y)
                print("\x1b[2J\x1b[H" + render(env, cell, trail[-12:]), flush=True)
                print(describe(current, hypotheses=8), last, sep="\n", flush=True)
    except KeyboardInterrupt:
        stream.cancel()  # type: ignore[no-untyped-call]
    return 0


def cmd_knowledge(args: argparse.Namespace) -> int:
    if args.action != "list" and args.id is None:
        print(f"ling knowledge {args.action}: which entry? give its id", file=sys.stderr)
        return 2
    with KnowledgeClient(operator().knowledge_address, operator().channel()) as client:
        if args.action == "list":
            for e in client.entries(args.trainer, args.fleet):
                print(provenance(e))
            return 0
        if args.action == "confirm":
            entry = client.confirm(args.id, args.trainer, args.fleet)
        else:
            change = client.share if args.action == "share" else client.revoke
            entry = change(args.id, args.trainer)
    print(provenance(entry))
    return 0


def provenance(entry: knowledge_pb2.KnowledgeEntry) -> str:
    """An entry in three lines: what it says, who taught it where and when, who confirmed it."""

    def when(stamp: Timestamp) -> str:
        return stamp.ToDatetime(tzinfo=UTC).strftime("%Y-%m-%d %H:%M UTC")

    scope = knowledge_pb2.Scope.Name(entry.scope).removeprefix("SCOPE_").lower()
    where = f" in fleet {entry.fleet}" if entry.fleet else ""
    confirmed = ", ".join(f"{c.trainer} ({when(c.time)})" for c in entry.confirmations)
    return "\n".join(
        (
            f"{entry.id}  {scope:7}  {entry.command!r} -> {entry.formula}  "
            f"({entry.environment or 'any environment'})",
            f"    taught by {entry.trainer} on {entry.robot or 'no robot'}{where}, "
            f"{entry.taught_count}x, first {when(entry.created)}, last {when(entry.updated)}; "
            f"used {entry.used_count}x",
            f"    confirmed by {confirmed}" if confirmed else "    confirmed by nobody",
        )
    )


def cmd_status(args: argparse.Namespace) -> int:
    if args.watch:
        return cmd_top(args)
    down = 0
    for name, address in (
        ("translator", operator().translator_address),
        ("knowledge", operator().knowledge_address),
        ("learner", operator().learner_address),
    ):
        problem = grpc_problem(address, timeout=2.0, credentials=operator().credentials)
        down += problem is not None
        print(f"{name:12} {address:22} {'up' if problem is None else 'DOWN: ' + problem}")
    with open_session(bus(), operator().credentials) as session:
        tokens = alive_tokens(session, args.timeout)
        readings = instance_metrics(session, tokens, args.timeout)
    print(f"on the bus ({len(tokens)}): " + (", ".join(tokens) if tokens else "nobody"))
    if tokens:
        print("\n" + fleet_table(readings))
    return 1 if down else 0


def cmd_top(args: argparse.Namespace) -> int:
    with (
        contextlib.suppress(KeyboardInterrupt),
        open_session(bus(), operator().credentials) as session,
    ):
        heard = Alive(session, f"{PREFIX}/alive/**")
        try:
            top(session, heard, args.interval, args.frames, clear=sys.stdout.isatty())
        finally:
            heard.close()
    return 0


def top(
    session: zenoh.Session, heard: Alive, interval: float, frames: int | None, clear: bool
) -> None:
    """A frame every ``interval`` s (the first after one, the time to hear the bus's tokens),
    ``frames`` of them or until Ctrl-C, rates against the frame before."""
    before: dict[str, Reading | None] = {}
    due = time.monotonic() + interval
    shown = 0
    while frames is None or shown < frames:
        time.sleep(max(0.0, due - time.monotonic()))
        due = max(due + interval, time.monotonic())  # a slow frame delays, never bunches, the next
        tokens = [key.removeprefix(f"{PREFIX}/alive/") for key in heard.tokens()]
        readings = instance_metrics(session, tokens, interval)
        header = (
            f"ling top  {time.strftime('%H:%M:%S')}  every {interval:g} s, Ctrl-C stops  "
            f"({len(tokens)} on the bus)"
        )
        start = "\x1b[2J\x1b[H" if clear else "\n" if shown else ""
        print(start + header + "\n" + fleet_table(readings, before), flush=True)
        before = readings
        shown += 1


#: Instances asked for their metrics at once (a fleet of hundreds of robots: in waves).
ASKED_AT_ONCE = 32


def instance_metrics(
    session: zenoh.Session, tokens: Sequence[str], timeout: float
) -> dict[str, Reading | None]:
    """Each token's instance's metrics by token, None where none came within ``timeout`` s;
    asked all at once. Exact keys: the router drops a wildcard query on its way to them."""

    def read(token: str) -> Reading | None:
        service, _, instance = token.partition("/")
        try:
            answer = ask(session, metrics_key(service, instance), timeout=timeout)
            if answer is None or answer.ok is None:
                return None
            return parse(answer.ok.payload.to_bytes().decode(), time.time())
        except ValueError:  # an instance no key can name, or no exposition in the answer
            return None

    with ThreadPoolExecutor(max_workers=min(ASKED_AT_ONCE, max(1, len(tokens)))) as pool:
        return dict(zip(tokens, pool.map(read, tokens), strict=True))


def alive_tokens(session: zenoh.Session, timeout: float) -> list[str]:
    """Every liveliness token on the bus (``service/instance``), heard for ``timeout`` s: a
    session opened a moment ago hears the tokens of some peers before others'."""
    heard = Alive(session, f"{PREFIX}/alive/**")
    try:
        time.sleep(timeout)  # no answer says "that is all": listen for the whole window
        return [key.removeprefix(f"{PREFIX}/alive/") for key in heard.tokens()]
    finally:
        heard.close()


def cmd_demo(args: argparse.Namespace) -> int:
    from ling_tools.demo import run

    return run(Path(args.var), seed=args.seed, body=args.body)


# --- parsing -------------------------------------------------------------------------------

TOP_LEGEND = """
The first frame comes after one interval, the time to hear the bus. On a terminal each frame
replaces the one before; written to a pipe or a file, frames follow each other with a blank
line between. The session on the bus is opened once, for every frame.
"""

N = TypeVar("N", int, float)


def seconds(text: str) -> float:
    """An argparse type: a number of seconds a Duration holds (the server checks its range)."""
    value = float(text)
    if not 0 <= value <= 1e6:  # NaN too
        raise argparse.ArgumentTypeError(f"must be 0 to 1,000,000 seconds, not {text}")
    return value


def positive(kind: Callable[[str], N]) -> Callable[[str], N]:
    """An argparse type: a number above 0 (an interval of 0 would spin)."""

    def convert(text: str) -> N:
        value = kind(text)
        if not value > 0:
            raise argparse.ArgumentTypeError(f"must be above 0, not {text}")
        return value

    convert.__name__ = kind.__name__  # argparse names it in "invalid float value: 'x'"
    return convert


def parser(settings: OperatorSettings) -> argparse.ArgumentParser:
    trainer, fleet = settings.acting()
    top = argparse.ArgumentParser(
        prog="ling", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    sub = top.add_subparsers(dest="command_name", required=True, metavar="COMMAND")

    def command(
        name: str, run: Callable[[argparse.Namespace], int], help_text: str
    ) -> argparse.ArgumentParser:
        p = sub.add_parser(name, help=help_text, description=help_text)
        p.set_defaults(run=run)
        return p

    up = command(
        "up",
        cmd_up,
        "start every service locally with embedded defaults; Ctrl-C, SIGTERM or SIGHUP stops "
        "them in order, and they die with it if it is killed. Refuses (exit 1) a var folder "
        "or a port that a running fleet uses",
    )
    up.add_argument("--robots", default="kuri-1,kuri-2", help="robot ids, comma-separated")
    up.add_argument("--environment", default="living_room", help="the robots' environment")
    up.add_argument("--body", choices=("pybullet", "grid"), default="pybullet")
    up.add_argument("--var", default="var", help="state and logs folder (default var)")
    up.add_argument(
        "--zenoh",
        help=f"where the bus router listens (default {DEFAULT_ZENOH}; {INSECURE_ZENOH} insecure)",
    )
    up.add_argument(
        "--ports",
        type=lambda text: [int(p) for p in text.split(",")],
        default=[DEFAULT_PORTS[name] for name in ("translator", "knowledge", "learner")],
        help="gRPC ports of translator, knowledge and learner (default %(default)s)",
    )
    up.add_argument("--timeout", type=float, default=600, help="seconds per service to start")
    up.add_argument(
        "--insecure",
        action="store_true",
        help="DEVELOPMENT ONLY: plaintext, nobody authenticated (also LING_INSECURE=true)",
    )

    teach = command("teach", cmd_teach, "start teaching a robot a task")
    teach.add_argument("robot", help="the robot's id, e.g. kuri-1")
    teach.add_argument("command", help='e.g. "go to the window then go to the fridge"')
    teach.add_argument(
        "--trainer",
        default=trainer,
        help=f"who teaches (default {trainer or 'the token'}'s: LING_TRAINER)",
    )
    teach.add_argument("--share", action="store_true", help="share what is learned with the fleet")
    teach.add_argument("--execute", action="store_true", help="execute the best hypothesis")
    teach.add_argument("--praise", action="append", default=[], help='your praise, e.g. "yes!"')
    teach.add_argument("--blame", action="append", default=[], help='your blame, e.g. "no!"')
    teach.add_argument(
        "--step-seconds",
        type=seconds,
        help="pause after each action, your time to judge it (default: the learner's, 1 s)",
    )
    teach.add_argument(
        "--reaction",
        nargs=2,
        type=seconds,
        metavar=("MIN", "MAX"),
        help="how many seconds after a step your feedback about it arrives: good, bad and say "
        "count for the steps shown that long before (default 0.2 0.8, the seed's)",
    )

    say = command("say", lambda a: feedback(a.robot, text=a.text), "spoken feedback")
    say.add_argument("robot")
    say.add_argument("text", help='"good job!", "no, the other way", "go to the fridge"')
    for name, value in (("good", 1.0), ("bad", -1.0)):
        p = command(name, functools.partial(cmd_value, value=value), f"feedback {value:+g}")
        p.add_argument("robot")
    finish = command("finish", cmd_finish, "the finish signal")
    finish.add_argument("robot")
    for name, yes in (("yes", True), ("no", False)):
        p = command(
            name,
            functools.partial(cmd_answer, yes=yes),
            f"answer {name} to the question the robot asked (another finish declines it)",
        )
        p.add_argument("robot")
    replace = command("replace", cmd_replace, "pick the robot up and put it in a cell")
    replace.add_argument("robot")
    replace.add_argument("x", type=int)
    replace.add_argument("y", type=int)
    watch = command("watch", cmd_watch, "follow a robot's session live")
    watch.add_argument("robot")
    watch.add_argument(
        "--plain", action="store_true", help="no screen clearing, one block per change"
    )

    know = command(
        "knowledge",
        cmd_knowledge,
        "list, share, revoke or confirm learned knowledge (with who taught it, where, when, "
        "and who confirmed it)",
    )
    know.add_argument("action", choices=("list", "share", "revoke", "confirm"))
    know.add_argument(
        "id",
        nargs="?",
        help="the entry (share, revoke: yours; confirm: another trainer's shared with your fleet)",
    )
    know.add_argument(
        "--trainer",
        default=trainer,
        help=f"whose view (default {trainer or 'the token'}'s: LING_TRAINER)",
    )
    know.add_argument(
        "--fleet",
        default=fleet,
        help=f"whose shared entries, and yours to confirm in (default {fleet or 'the token'}'s:"
        " LING_FLEET)",
    )

    status = command(
        "status",
        cmd_status,
        "which services and robots are up, and each instance's version, uptime and figures",
    )
    status.epilog = LEGEND
    status.formatter_class = argparse.RawDescriptionHelpFormatter
    status.add_argument(
        "--timeout",
        type=positive(float),
        default=3.0,
        help="seconds to listen for the bus's tokens, then for each instance's metrics to "
        "answer (default 3; with --watch the interval is that time)",
    )
    status.add_argument("--watch", action="store_true", help="the same as `ling top`")
    live = command(
        "top",
        cmd_top,
        "the fleet live: the table of `ling status` every few seconds, with rates per second "
        "since the frame before; Ctrl-C stops (exit 0)",
    )
    live.epilog = LEGEND + TOP_LEGEND
    live.formatter_class = argparse.RawDescriptionHelpFormatter
    for p, only in ((status, "with --watch: "), (live, "")):
        p.add_argument(
            "--interval",
            type=positive(float),
            default=2.0,
            help=f"{only}seconds between two frames, and the time each instance has to answer "
            "(default 2)",
        )
        p.add_argument(
            "--frames",
            type=positive(int),
            help=f"{only}stop after this many frames (scripts, tests); default: until Ctrl-C",
        )

    demo = command("demo", cmd_demo, "the teaching demo across every service")
    demo.add_argument("--var", default="var", help="state and logs folder (default var)")
    demo.add_argument("--seed", type=int, default=0)
    demo.add_argument("--body", choices=("pybullet", "grid"), default="pybullet")

    gltl.add_commands(command("gltl", gltl.run, gltl.DESCRIPTION))
    certs.add_commands(
        command(
            "certs", lambda a: certs.run_certs(a, settings.pki_dir), "the fleet's certificates"
        ),
        command("token", lambda a: certs.run_token(a, settings.pki_dir), "a trainer's token"),
    )
    return top


def main(argv: Sequence[str] | None = None) -> int:
    try:
        settings = operator()
    except SettingsError as exc:
        print(f"ling: bad configuration: {exc}", file=sys.stderr)
        return 2
    args = parser(settings).parse_args(argv)
    # Ctrl-C is how `up`, `watch` and `demo` stop, even when started from a background job,
    # which starts its children with SIGINT ignored (Python then installs no handler).
    signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        return int(args.run(args))
    except SettingsError as exc:
        print(f"ling {args.command_name}: {exc}", file=sys.stderr)
        return 2
    except grpc.RpcError as exc:
        code = exc.code() if isinstance(exc, grpc.Call) else None
        details = exc.details() if isinstance(exc, grpc.Call) else str(exc)
        print(
            f"ling {args.command_name}: {code.name if code else 'error'}: {details}",
            file=sys.stderr,
        )
        return 1


if __name__ == "__main__":
    sys.exit(main())
