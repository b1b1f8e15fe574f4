"""Sessions' turns on a bounded pool (learner.strands): a strand's turns never overlap and keep
their order, many strands share a few threads, and a strand waits on the pool's timer without
holding a thread."""

from __future__ import annotations

import itertools
import threading
import time
from collections.abc import Iterator

import pytest

from learner.strands import Pool, Strand, Turn
from ling.waiting import wait_until


@pytest.fixture
def pool() -> Iterator[Pool]:
    opened = Pool(workers=4, name="test-strands")
    yield opened
    opened.stop()


def test_a_strands_turns_never_overlap_and_a_wake_while_running_is_one_more_turn(
    pool: Pool,
) -> None:
    inside, overlaps, turns = threading.Lock(), [], []

    def turn() -> float | None:
        if not inside.acquire(blocking=False):
            overlaps.append(time.monotonic())
            return None
        try:
            turns.append(threading.current_thread().name)
            time.sleep(0.002)
        finally:
            inside.release()
        return None

    strand = pool.strand(turn)

    def waking() -> None:
        for _ in range(200):
            strand.wake()

    wakers = [threading.Thread(target=waking) for _ in range(4)]
    for waker in wakers:
        waker.start()
    for waker in wakers:
        waker.join()
    assert not overlaps
    before = len(turns)
    strand.wake()
    assert wait_until(lambda: len(turns) > before, 5)  # a wake after the turns always runs one


def test_many_strands_share_the_pools_threads_and_keep_their_order(pool: Pool) -> None:
    seen: dict[int, list[int]] = {n: [] for n in range(200)}
    steps: dict[int, int] = dict.fromkeys(seen, 0)
    threads: set[str] = set()
    lock = threading.Lock()

    def turn_of(n: int) -> Turn:
        def turn() -> float | None:
            steps[n] += 1
            seen[n].append(steps[n])
            with lock:
                threads.add(threading.current_thread().name)
            return time.monotonic() + 0.01 if steps[n] < 5 else None

        return turn

    strands = [pool.strand(turn_of(n)) for n in seen]
    for strand in strands:
        strand.wake()
    assert wait_until(lambda: all(len(s) == 5 for s in seen.values()), 20)
    assert all(s == [1, 2, 3, 4, 5] for s in seen.values())  # each strand's own order
    assert len(threads) <= 4  # the pool's workers, not a thread per strand


def test_a_strand_waits_on_the_timer_and_a_wake_comes_sooner(pool: Pool) -> None:
    times: list[float] = []

    def turn() -> float | None:
        times.append(time.monotonic())
        return times[0] + 30.0 if len(times) == 1 else None  # the next step in 30 s

    threads = threading.active_count()
    waiting = [pool.strand(lambda: time.monotonic() + 30.0) for _ in range(200)]
    for other in waiting:
        other.wake()
    strand = pool.strand(turn)
    strand.wake()
    assert wait_until(lambda: len(times) == 1, 5)
    assert threading.active_count() <= threads + 4  # 201 waiting strands: the pool's 4 threads
    strand.wake()  # a request comes before the step is due
    assert wait_until(lambda: len(times) == 2, 5)
    assert times[1] - times[0] < 5


def test_a_timer_brings_the_next_turn_when_due(pool: Pool) -> None:
    times: list[float] = []

    def turn() -> float | None:
        times.append(time.monotonic())
        return times[-1] + 0.05 if len(times) < 4 else None

    pool.strand(turn).wake()
    assert wait_until(lambda: len(times) == 4, 5)
    gaps = [b - a for a, b in itertools.pairwise(times)]
    assert all(gap >= 0.049 for gap in gaps), gaps


def test_an_ended_strand_takes_no_more_turns_and_is_not_live(pool: Pool) -> None:
    turns: list[int] = []
    holder: list[Strand] = []

    def turn() -> float | None:
        turns.append(1)
        holder[0].end()
        return time.monotonic()  # due at once, but it is its last

    strand = pool.strand(turn)
    holder.append(strand)
    assert pool.live() == 1
    strand.wake()
    assert strand.ended.wait(5)
    strand.wake()
    assert pool.live() == 0 and turns == [1]


def test_a_failing_turn_does_not_end_its_strand(pool: Pool) -> None:
    turns: list[int] = []

    def turn() -> float | None:
        turns.append(1)
        if len(turns) == 1:
            raise RuntimeError("a bug")
        return None

    pool.strand(turn).wake()
    assert wait_until(lambda: len(turns) == 2, 5)  # tried again a second later
