"""map_ahead: the work-ahead helper of the ASL reader and the front end's equalisation."""

from __future__ import annotations

import threading
import time
from collections.abc import Iterator

import pytest

from adf_vio.io.ahead import map_ahead


def test_results_come_in_order_and_unmapped_items_pass_as_they_are() -> None:
    items = list(range(20))
    out = list(map_ahead(lambda x: -x, items, 3, when=lambda x: x % 3 == 0))
    assert out == [-x if x % 3 == 0 else x for x in items]


def test_the_function_runs_in_one_worker_thread_ahead_of_the_caller() -> None:
    seen: list[tuple[int, str]] = []

    def fn(x: int) -> int:
        seen.append((x, threading.current_thread().name))
        return x

    gen = map_ahead(fn, range(10), 4, name='test_ahead')
    assert next(gen) == 0
    deadline = time.monotonic() + 5.0
    while len(seen) < 4 and time.monotonic() < deadline:
        time.sleep(0.01)
    assert [x for x, _ in seen] == [0, 1, 2, 3]  # depth 4 mapped ahead, no more
    assert {name.split('_')[0] for _, name in seen} == {'test'}
    assert list(gen) == list(range(1, 10))
    assert len({name for _, name in seen}) == 1


def test_a_source_error_comes_after_the_items_read_before_it() -> None:
    def source() -> Iterator[int]:
        yield 1
        yield 2
        raise ValueError('source broke')

    gen = map_ahead(lambda x: x * 10, source(), 5)
    assert next(gen) == 10
    assert next(gen) == 20
    with pytest.raises(ValueError, match='source broke'):
        next(gen)


def test_an_error_of_the_function_is_raised_at_its_item() -> None:
    def fn(x: int) -> int:
        if x == 2:
            raise RuntimeError('bad item 2')
        return x

    gen = map_ahead(fn, range(5), 3)
    assert [next(gen), next(gen)] == [0, 1]
    with pytest.raises(RuntimeError, match='bad item 2'):
        next(gen)


def test_closing_early_cancels_the_queued_work_and_joins_the_thread() -> None:
    calls: list[int] = []

    def slow(x: int) -> int:
        calls.append(x)
        time.sleep(0.02)
        return x

    before = threading.active_count()
    gen = map_ahead(slow, range(100), 5)
    assert next(gen) == 0
    gen.close()
    assert len(calls) <= 6  # the first, the ones running or queued when it closed
    assert threading.active_count() == before


def test_max_buffer_bounds_the_items_passed_through_ahead() -> None:
    read: list[int] = []

    def source() -> Iterator[int]:
        for x in range(1000):
            read.append(x)
            yield x

    gen = map_ahead(lambda x: x, source(), 2, when=lambda x: x % 100 == 0, max_buffer=10)
    assert next(gen) == 0
    assert len(read) <= 11
    assert list(gen) == list(range(1, 1000))
