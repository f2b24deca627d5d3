"""Stereo pairing by stamp and the reorder buffer that orders IMU and frames (no DDS)."""

from __future__ import annotations

import numpy as np
import pytest

from adf_vio.io.types import ImuSample, StereoFrame
from adf_vio.ros.pairing import Sequencer, StereoPairer

MS = 1_000_000
IMG = np.zeros((2, 2), np.uint8)


class FakeClock:
    """A settable monotonic clock [s]."""

    def __init__(self) -> None:
        self.t = 0.0

    def __call__(self) -> float:
        return self.t


def _imu(stamp_ns: int) -> ImuSample:
    return ImuSample(stamp_ns, np.zeros(3), np.zeros(3))


def _frame(stamp_ns: int) -> StereoFrame:
    return StereoFrame(stamp_ns, IMG, IMG)


def _drain(seq: Sequencer) -> list[tuple[str, int]]:
    out = []
    while (item := seq.pop()) is not None:
        out.append(('imu' if isinstance(item, ImuSample) else 'frame', item.stamp_ns))
    return out


def test_left_and_right_pair_in_any_arrival_order_within_the_tolerance() -> None:
    pairer = StereoPairer(tolerance_ns=MS)
    assert pairer.add('right', 100 * MS, IMG) is None
    frame = pairer.add('left', 100 * MS + MS // 2, IMG + 1)
    assert frame is not None
    assert frame.stamp_ns == 100 * MS + MS // 2  # the left stamp
    assert frame.left[0, 0] == 1
    assert pairer.pending == 0
    assert pairer.add('left', 150 * MS, IMG) is None
    assert pairer.add('right', 152 * MS, IMG) is None  # 2 ms apart: no pair


def test_one_camera_a_second_ahead_of_the_other_still_pairs_every_frame() -> None:
    # DDS does not order across topics: a 20-frame burst of one side can arrive whole first.
    pairer = StereoPairer(tolerance_ns=MS, jump_back_ns=500 * MS)
    for k in range(20):
        assert pairer.add('right', k * 50 * MS, IMG) is None
    frames = [pairer.add('left', k * 50 * MS, IMG) for k in range(20)]
    assert [f.stamp_ns for f in frames if f is not None] == [k * 50 * MS for k in range(20)]
    assert sum(pairer.counts.values()) == 0
    assert pairer.pending == 0


def test_images_that_can_no_longer_pair_are_dropped_and_counted() -> None:
    pairer = StereoPairer(tolerance_ns=MS, max_pending=2)
    pairer.add('left', 0, IMG)  # its right image never comes
    pairer.add('right', 50 * MS, IMG)
    assert pairer.add('left', 50 * MS, IMG) is not None
    assert pairer.counts['unpaired_left'] == 1
    for k in range(1, 5):  # a missing right camera: the pending left images stay bounded
        pairer.add('left', 100 * MS * k, IMG)
    assert pairer.pending == 2
    assert pairer.counts['unpaired_left'] == 3
    pairer.add('left', 400 * MS, IMG)
    assert pairer.counts['duplicate_image'] == 1
    with pytest.raises(ValueError, match="side must be 'left' or 'right'"):
        pairer.add('middle', 0, IMG)


def test_a_frame_waits_for_imu_up_to_its_stamp_and_ties_put_imu_first() -> None:
    clock = FakeClock()
    seq = Sequencer(clock=clock)
    for k in range(5):
        seq.push_imu(_imu(k * 5 * MS))
    seq.push_frame(_frame(25 * MS))  # IMU only up to 20 ms so far
    assert _drain(seq) == [
        ('imu', 0),
        ('imu', 5 * MS),
        ('imu', 10 * MS),
        ('imu', 15 * MS),
        ('imu', 20 * MS),
    ]
    seq.push_imu(_imu(25 * MS))
    seq.push_imu(_imu(30 * MS))
    assert _drain(seq) == [('imu', 25 * MS), ('frame', 25 * MS)]
    assert seq.pending == (1, 0)  # 30 ms waits: a frame for it may still come


def _flow(seq: Sequencer, frames_ms: list[int], imu_ms: list[int]) -> list[tuple[str, int]]:
    """Push IMU every 5 ms up to each frame, then the frame, draining after every push."""
    out = []
    for f in frames_ms:
        for s in [t for t in imu_ms if t <= f]:
            seq.push_imu(_imu(s * MS))
            out += _drain(seq)
        imu_ms = [t for t in imu_ms if t > f]
        seq.push_frame(_frame(f * MS))
        out += _drain(seq)
    return out


def test_imu_before_the_next_frame_leaves_without_waiting_for_it() -> None:
    seq = Sequencer(clock=FakeClock())  # imu_release_fraction 0.8
    frames = [0, 50, 100, 150]
    out = _flow(seq, frames, list(range(0, 151, 5)))
    assert [s // MS for _, s in out if _ == 'frame'] == frames
    # three 50 ms intervals seen: IMU less than 40 ms after the last frame leaves once IMU
    # 10 ms newer is in
    for t in range(155, 200, 5):
        seq.push_imu(_imu(t * MS))
    assert _drain(seq) == [('imu', t * MS) for t in range(155, 190, 5)]
    assert seq.pending == (2, 0)  # 190 and 195 ms wait for the frame at 200 ms
    seq.push_frame(_frame(200 * MS))
    seq.push_imu(_imu(200 * MS))
    assert _drain(seq) == [
        ('imu', 190 * MS),
        ('imu', 195 * MS),
        ('imu', 200 * MS),
        ('frame', 200 * MS),
    ]
    # the same stream in the same order as with the release off, which holds everything
    off = Sequencer(clock=FakeClock(), imu_release_fraction=0.0)
    held = _flow(off, frames, list(range(0, 151, 5)))
    for t in range(155, 200, 5):
        off.push_imu(_imu(t * MS))
    assert _drain(off) == []
    assert off.pending == (9, 0)
    off.push_frame(_frame(200 * MS))
    off.push_imu(_imu(200 * MS))
    held += _drain(off)
    early = out + [('imu', t * MS) for t in range(155, 190, 5)]
    early += [('imu', 190 * MS), ('imu', 195 * MS), ('imu', 200 * MS), ('frame', 200 * MS)]
    assert held == early


def test_the_early_release_waits_for_three_intervals_and_restarts_after_a_jump() -> None:
    seq = Sequencer(clock=FakeClock(), jump_back_s=0.5)
    t0 = 10_000  # [ms]
    _flow(seq, [t0, t0 + 50, t0 + 100], list(range(t0, t0 + 101, 5)))  # two intervals only
    for t in range(105, 145, 5):
        seq.push_imu(_imu((t0 + t) * MS))
    assert _drain(seq) == []
    seq.push_frame(_frame((t0 + 150) * MS))
    seq.push_imu(_imu((t0 + 145) * MS))
    seq.push_imu(_imu((t0 + 150) * MS))
    assert _drain(seq)[-1] == ('frame', (t0 + 150) * MS)
    seq.push_imu(_imu((t0 + 155) * MS))
    seq.push_imu(_imu((t0 + 165) * MS))
    assert _drain(seq) == [('imu', (t0 + 155) * MS)]  # three intervals now
    # a jump back (a looped bag): the old pass leaves, the jump is raised, and the new pass
    # knows no interval yet: its IMU waits for frames again
    _flow(seq, [0], [0])
    assert seq.jumped_back
    seq.jumped_back = False
    _drain(seq)
    for t in range(5, 40, 5):
        seq.push_imu(_imu(t * MS))
    assert _drain(seq) == []
    assert 'frame_late' not in seq.counts


def test_a_frame_earlier_than_its_interval_is_late_and_shortens_the_release() -> None:
    seq = Sequencer(clock=FakeClock())
    _flow(seq, [0, 50, 100, 150], list(range(0, 151, 5)))
    for t in (155, 160, 165, 170, 175, 180, 185):
        seq.push_imu(_imu(t * MS))
    assert [s // MS for _, s in _drain(seq)] == [155, 160, 165, 170, 175]
    seq.push_frame(_frame(170 * MS))  # the camera sped up: IMU at 175 ms has left
    assert seq.counts['frame_late'] == 1
    seq.push_imu(_imu(195 * MS))
    # the last frame out is still 150 ms; the shortest interval is now 20 ms: 180 ms waits
    assert _drain(seq) == []
    assert seq.pending == (3, 0)


def test_imu_swapped_on_the_way_is_put_back_in_order_before_it_leaves_early() -> None:
    seq = Sequencer(clock=FakeClock())
    _flow(seq, [0, 50, 100, 150], list(range(0, 151, 5)))
    out = []
    for t in (160, 155, 165, 170, 175):  # 155 and 160 swapped
        seq.push_imu(_imu(t * MS))
        out += _drain(seq)
    assert [s // MS for _, s in out] == [155, 160, 165]  # 10 ms behind the newest
    assert 'imu_late' not in seq.counts


def test_reordered_imu_is_sorted_and_late_or_duplicate_samples_are_counted() -> None:
    clock = FakeClock()
    seq = Sequencer(clock=clock, image_delay_s=0.01)
    for s in (10, 0, 5, 5, 30):
        seq.push_imu(_imu(s * MS))
    assert _drain(seq) == [('imu', 0), ('imu', 5 * MS), ('imu', 10 * MS)]
    seq.push_imu(_imu(2 * MS))  # older than what left already
    seq.push_imu(_imu(10 * MS))
    assert seq.counts == {'imu_duplicate': 2, 'imu_late': 1}


def test_a_frame_is_released_on_timeout_when_the_imu_stops() -> None:
    clock = FakeClock()
    seq = Sequencer(clock=clock, imu_timeout_s=0.5)
    seq.push_imu(_imu(0))
    seq.push_frame(_frame(50 * MS))
    assert _drain(seq) == [('imu', 0)]
    clock.t = 0.6
    assert _drain(seq) == []  # armed: the callbacks may still deliver IMU held by DDS
    clock.t = 0.62
    seq.push_imu(_imu(5 * MS))  # they did: start again
    assert _drain(seq) == [('imu', 5 * MS)]
    clock.t = 0.64
    assert _drain(seq) == []
    clock.t = 0.7
    assert _drain(seq) == [('frame', 50 * MS)]
    assert seq.counts['frame_timeout'] == 1
    seq.push_imu(_imu(20 * MS))  # arrives after the frame: late
    assert seq.counts['imu_late'] == 1


def test_without_a_camera_imu_flows_after_the_image_delay() -> None:
    seq = Sequencer(clock=FakeClock(), image_delay_s=0.1)
    for k in range(30):
        seq.push_imu(_imu(k * 5 * MS))
    out = _drain(seq)
    assert [s for _, s in out] == [
        k * 5 * MS for k in range(30) if 145 * MS - k * 5 * MS > 100 * MS
    ]


def test_frames_overflowing_the_bounded_queue_are_dropped_and_counted() -> None:
    seq = Sequencer(clock=FakeClock(), max_frames=3)
    for k in range(10):
        seq.push_frame(_frame(k * 50 * MS))
    assert seq.pending == (0, 3)
    assert seq.counts['frame_overflow'] == 7
    seq.push_frame(_frame(450 * MS))
    assert seq.counts['frame_duplicate'] == 1


def test_a_frame_older_than_released_imu_is_late() -> None:
    seq = Sequencer(clock=FakeClock())
    seq.push_imu(_imu(0))
    seq.push_frame(_frame(10 * MS))
    seq.push_imu(_imu(20 * MS))
    assert _drain(seq) == [('imu', 0), ('frame', 10 * MS)]
    seq.push_frame(_frame(5 * MS))
    assert seq.counts['frame_late'] == 1


def test_a_jump_back_in_time_delivers_the_old_pass_then_flags_the_jump() -> None:
    seq = Sequencer(clock=FakeClock(), jump_back_s=1.0)
    seq.push_imu(_imu(5_000 * MS))
    seq.push_frame(_frame(5_000 * MS))
    seq.push_imu(_imu(5_005 * MS))
    seq.push_frame(_frame(5_050 * MS))  # waits for IMU covering it
    assert len(_drain(seq)) == 3
    seq.push_imu(_imu(0))  # the next pass
    seq.push_frame(_frame(0))
    assert not seq.jumped_back
    assert seq.pending == (1, 2)
    # The old pass's pending frame leaves first (nothing dropped), then the jump is raised
    # (pop returns None once), then the new pass.
    assert _drain(seq) == [('frame', 5_050 * MS)]
    assert seq.jumped_back
    seq.jumped_back = False
    seq.push_imu(_imu(5 * MS))
    assert _drain(seq) == [('imu', 0), ('frame', 0)]
    assert not any(seq.counts.values())


def test_flush_returns_everything_in_stamp_order_like_the_offline_stream() -> None:
    rng = np.random.default_rng(3)
    seq = Sequencer(clock=FakeClock(), max_imu=10_000, max_frames=100)
    imu = [k * 5 * MS for k in range(100)]
    frames = [k * 50 * MS for k in range(10)]
    items = [('imu', s) for s in imu] + [('frame', s) for s in frames]
    for i in rng.permutation(len(items)):
        kind, s = items[i]
        if kind == 'imu':
            seq.push_imu(_imu(s))
        else:
            seq.push_frame(_frame(s))
    out = [('imu' if isinstance(x, ImuSample) else 'frame', x.stamp_ns) for x in seq.flush()]
    expected = sorted(items, key=lambda it: (it[1], it[0] != 'imu'))
    assert out == expected


def test_imu_after_the_last_frame_leaves_once_the_stream_has_been_quiet() -> None:
    clock = FakeClock()
    seq = Sequencer(clock=clock, imu_timeout_s=0.5, image_delay_s=0.1)
    seq.push_imu(_imu(0))
    seq.push_frame(_frame(0))
    seq.push_imu(_imu(5 * MS))
    assert _drain(seq) == [('imu', 0), ('frame', 0)]
    clock.t = 0.6
    assert _drain(seq) == []
    clock.t = 0.66
    assert _drain(seq) == [('imu', 5 * MS)]


def test_pending_images_of_a_previous_loop_pass_are_dropped_not_paired() -> None:
    pairer = StereoPairer(tolerance_ns=MS, jump_back_ns=500 * MS)
    pairer.add('left', 2_000 * MS, IMG)  # the last left image of pass 1, right never came
    assert pairer.add('left', 0, IMG) is None  # pass 2 starts
    assert pairer.counts['unpaired_left'] == 1
    frame = pairer.add('right', 0, IMG)
    assert frame is not None
    assert frame.stamp_ns == 0


def test_old_pass_imu_arriving_after_the_new_pass_images_is_dropped() -> None:
    clock = FakeClock()
    seq = Sequencer(clock=clock, jump_back_s=0.5)
    for k in range(10):
        seq.push_imu(_imu((1_000 + k * 5) * MS))
    seq.push_frame(_frame(1_000 * MS))
    _drain(seq)
    seq.push_frame(_frame(0))  # new pass: its images overtook the old pass' last IMU
    seq.push_imu(_imu(1_050 * MS))  # old pass, delivered late: out of order now, dropped
    seq.push_imu(_imu(0))
    assert seq.counts['imu_cleared_time_jump'] == 1
    old = _drain(seq)  # the 9 samples pending at the jump are delivered, not dropped
    assert old == [('imu', (1_000 + k * 5) * MS) for k in range(1, 10)]
    assert seq.jumped_back
    seq.jumped_back = False
    assert _drain(seq) == [('imu', 0), ('frame', 0)]
    clock.t = 3.0  # after the guard, a forward jump (an IMU gap) is data again
    seq.push_imu(_imu(900 * MS))
    assert seq.counts['imu_cleared_time_jump'] == 1
    assert seq.pending == (1, 0)
