"""Stereo pairing by stamp and the bounded reorder buffer between ROS callbacks and the estimator.

Plain Python (no rclpy), so that the ordering rules are tested without DDS.

Ordering rule (what makes the node feed the estimator in the same order as the offline run):
items leave the :class:`Sequencer` in stamp order, IMU before a frame on equal stamps.
- A stereo frame at ``t`` leaves once IMU with a stamp >= ``t`` has arrived (so every IMU
  sample up to ``t`` is in), or ``imu_timeout_s`` of wall time after it arrived (IMU gap
  or no IMU stream).
- An IMU sample at ``s`` leaves when a pending frame is later than ``s``; when it is
  earlier than ``imu_release_fraction`` of the camera's frame interval after the last frame
  (the shortest of the last 8 intervals between arriving frames: the next frame cannot be
  that early, so the filter propagates it while it waits, not when the frame is there) and
  IMU ``imu_reorder_s`` newer has arrived (a sample swapped on the way is still put back in
  order); or
  when it is older than the newest IMU by more than ``image_delay_s`` or waited
  ``imu_timeout_s`` of wall time (no frame for ``s`` can still come: camera missing, slower
  than that, or the stream ended). The early release starts once 3 intervals are known; a
  frame that comes earlier after all (a camera whose rate rises) is late (counted), and the
  interval it gives shortens the next ones.
- Late items (older than what already left) are dropped and counted; so are duplicates and
  overflow of the bounded buffers. A jump back in time by more than ``jump_back_s`` (a bag
  replayed in a loop) clears the buffers and is reported so that the node resets.
"""

from __future__ import annotations

import heapq
import time
from collections import Counter, deque
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from adf_vio.io.types import ImuSample, Item, StereoFrame


@dataclass
class StereoPairer:
    """Pair left and right images whose stamps differ by at most ``tolerance_ns``.

    Attributes:
        tolerance_ns: Largest left/right stamp difference of a pair [ns].
        max_pending: Unpaired images kept per side; older ones are dropped and counted. DDS
            does not order messages across topics: one camera's burst may arrive whole before
            the other's (seen with rclpy's EventsExecutor), so this holds 1.6 s at 20 Hz.
        jump_back_ns: An image this much older than the newest of its own camera starts a
            new pass over a looped bag: pending images newer than it by as much belong to the
            previous pass and are dropped (counted) [ns]. The other camera being ahead is no
            jump.
        counts: Drop counters (``unpaired_left``, ``unpaired_right``, ``duplicate_image``).
    """

    tolerance_ns: int = 1_000_000
    max_pending: int = 32
    jump_back_ns: int = 500_000_000
    counts: Counter[str] = field(default_factory=Counter)
    _pending: dict[str, dict[int, NDArray[np.uint8]]] = field(
        default_factory=lambda: {'left': {}, 'right': {}}
    )
    _newest: dict[str, int] = field(default_factory=dict)

    def add(self, side: str, stamp_ns: int, image: NDArray[np.uint8]) -> StereoFrame | None:
        """Add one image; returns the stereo frame it completes, or None.

        Args:
            side: 'left' or 'right'.
            stamp_ns: Image stamp [ns].
            image: Grey image, shape (H, W), uint8.

        Returns:
            The paired frame (stamped with the left stamp) or None.
        """
        if side not in self._pending:
            msg = f"side must be 'left' or 'right', got {side!r}"
            raise ValueError(msg)
        other = 'right' if side == 'left' else 'left'
        mine, theirs = self._pending[side], self._pending[other]
        newest = self._newest.get(side)
        if newest is not None and stamp_ns < newest - self.jump_back_ns:
            for name, pending in self._pending.items():  # a previous pass (bag loop)
                for s in [s for s in pending if s > stamp_ns + self.jump_back_ns]:
                    del pending[s]
                    self.counts[f'unpaired_{name}'] += 1
            newest = None
        self._newest[side] = stamp_ns if newest is None else max(newest, stamp_ns)
        if stamp_ns in mine:
            self.counts['duplicate_image'] += 1
            return None
        best = min(theirs, key=lambda s: abs(s - stamp_ns), default=None)
        if best is not None and abs(best - stamp_ns) <= self.tolerance_ns:
            partner = theirs.pop(best)
            left_stamp = stamp_ns if side == 'left' else best
            self._drop_older(left_stamp)
            left, right = (image, partner) if side == 'left' else (partner, image)
            return StereoFrame(stamp_ns=left_stamp, left=left, right=right)
        mine[stamp_ns] = image
        while len(mine) > self.max_pending:
            del mine[min(mine)]
            self.counts[f'unpaired_{side}'] += 1
        return None

    def _drop_older(self, stamp_ns: int) -> None:
        for side, pending in self._pending.items():
            for s in [s for s in pending if s < stamp_ns - self.tolerance_ns]:
                del pending[s]
                self.counts[f'unpaired_{side}'] += 1

    def clear(self) -> None:
        """Forget every pending image (not counted: used on resets)."""
        for pending in self._pending.values():
            pending.clear()
        self._newest.clear()

    @property
    def pending(self) -> int:
        """Number of images waiting for their partner."""
        return sum(len(p) for p in self._pending.values())


#: Stereo frames the node's reorder buffer holds while they wait for IMU covering their stamps
#: (the ``max_pending_frames`` parameter; 1.5 s at 20 Hz).
MAX_PENDING_FRAMES = 30


@dataclass
class Sequencer:
    """Bounded reorder buffer: IMU samples and stereo frames out in stamp order.

    Attributes:
        imu_timeout_s: Wall time a frame waits for IMU covering its stamp [s].
        image_delay_s: How far (in stamps) IMU may run ahead of the newest frame before it is
            released without a frame [s].
        max_frames: Pending frames kept; the oldest is dropped and counted beyond it.
        max_imu: Pending IMU samples kept; beyond it the oldest is released by pop(), or
            dropped and counted (imu_overflow) when a sample arrives and nobody pops.
        imu_release_fraction: IMU stamped less than this fraction of the frame interval after
            the last frame leaves without waiting for the next frame (0: off) [-].
        imu_reorder_s: Such IMU leaves once IMU this much newer (in stamps) has arrived, so
            that samples swapped on the way are put back in order first [s].
        jump_back_s: A stamp this much older than the last released one is a time jump [s].
        confirm_s: A release on wall time happens only after the condition held this long with
            nothing pushed meanwhile [s]: after the process was descheduled (a loaded
            machine), the callbacks first deliver what DDS already holds.
        counts: Drop counters (``imu_late``, ``imu_duplicate``, ``frame_late``,
            ``frame_duplicate``, ``frame_overflow``) and ``frame_timeout`` (released on timeout).
        clock: Wall clock [s] (monotonic).
    """

    imu_timeout_s: float = 0.5
    image_delay_s: float = 0.1
    max_frames: int = MAX_PENDING_FRAMES
    max_imu: int = 4000
    imu_release_fraction: float = 0.8
    imu_reorder_s: float = 0.01
    jump_back_s: float = 0.5
    confirm_s: float = 0.05
    counts: Counter[str] = field(default_factory=Counter)
    clock: Callable[[], float] = time.monotonic
    _imu: list[tuple[int, int, float, ImuSample]] = field(default_factory=list)
    _imu_stamps: set[int] = field(default_factory=set)
    _frames: list[tuple[int, float, StereoFrame]] = field(default_factory=list)
    _seq: int = 0
    _last_out_ns: int | None = None
    _last_imu_ns: int | None = None
    _last_frame_ns: int | None = None
    _newest_imu_ns: int | None = None
    _newest_frame_ns: int | None = None
    _intervals: deque[int] = field(default_factory=lambda: deque(maxlen=8))
    _last_push: float = 0.0
    _armed_at: float | None = None
    _guard_until: float = 0.0
    _since_jump_ns: int | None = None
    jump_guard_s: float = 2.0
    jumped_back: bool = False
    _tail: deque[Item] = field(default_factory=deque)
    _tail_pending: bool = False

    def __post_init__(self) -> None:
        if not 0.0 <= self.imu_release_fraction < 1.0:
            msg = f'imu_release_fraction must be in [0, 1), got {self.imu_release_fraction}'
            raise ValueError(msg)

    def _check_jump(self, stamp_ns: int) -> None:
        if self._last_out_ns is not None and stamp_ns < self._last_out_ns - int(
            self.jump_back_s * 1e9
        ):
            # The finished pass's pending items are still in order: they leave first (as at
            # the end of a stream), then ``jumped_back`` is raised for the reset, then the
            # new pass follows. Only what arrives late from the old pass is dropped.
            self._tail.extend(self.flush())
            self._forget()
            self._tail_pending = True
            self._guard_until = self.clock() + self.jump_guard_s
            self._since_jump_ns = stamp_ns

    def _old_pass(self, stamp_ns: int) -> bool:
        """Whether a message arriving just after a jump back still belongs to the old pass.

        Topics are delivered independently: the first images of a new pass can overtake the
        last IMU samples of the previous one. For ``jump_guard_s`` after a jump, a stamp far
        ahead of everything since the jump is from the old pass.
        """
        if self._since_jump_ns is None or self.clock() >= self._guard_until:
            self._since_jump_ns = None
            return False
        if stamp_ns > self._since_jump_ns + int(self.jump_back_s * 1e9):
            return True
        self._since_jump_ns = max(self._since_jump_ns, stamp_ns)
        return False

    def _wall_release(self, now: float) -> bool:
        """Whether a wall-time release may happen now (see ``confirm_s``)."""
        if self._armed_at is None or self._last_push > self._armed_at:
            self._armed_at = now
            return False
        if now - self._armed_at >= self.confirm_s:
            self._armed_at = None
            return True
        return False

    def push_imu(self, sample: ImuSample) -> None:
        """Add an IMU sample (late or duplicate samples are dropped and counted)."""
        self._last_push = self.clock()
        self._check_jump(sample.stamp_ns)
        s = sample.stamp_ns
        if self._old_pass(s):
            self.counts['imu_cleared_time_jump'] += 1
            return
        if self._last_imu_ns is not None and s <= self._last_imu_ns:
            key = 'imu_duplicate' if s == self._last_imu_ns else 'imu_late'
            self.counts[key] += 1
            return
        if self._last_frame_ns is not None and s <= self._last_frame_ns:
            self.counts['imu_late'] += 1
            return
        if s in self._imu_stamps:
            self.counts['imu_duplicate'] += 1
            return
        self._seq += 1
        heapq.heappush(self._imu, (s, self._seq, self.clock(), sample))
        self._imu_stamps.add(s)
        # A stalled consumer must not grow the queue: the oldest samples go, counted.
        while len(self._imu) > self.max_imu:
            self._release_imu()
            self.counts['imu_overflow'] += 1
        if self._newest_imu_ns is None or s > self._newest_imu_ns:
            self._newest_imu_ns = s

    def push_frame(self, frame: StereoFrame) -> None:
        """Add a stereo frame (late, duplicate or overflowing frames are dropped and counted)."""
        self._last_push = self.clock()
        self._check_jump(frame.stamp_ns)
        s = frame.stamp_ns
        if self._old_pass(s):
            self.counts['frame_cleared_time_jump'] += 1
            return
        if s == self._last_frame_ns:
            self.counts['frame_duplicate'] += 1
            return
        if self._newest_frame_ns is None or s > self._newest_frame_ns:
            if self._newest_frame_ns is not None:
                self._intervals.append(s - self._newest_frame_ns)
            self._newest_frame_ns = s
        if (self._last_frame_ns is not None and s < self._last_frame_ns) or (
            self._last_imu_ns is not None and s < self._last_imu_ns
        ):
            self.counts['frame_late'] += 1
            return
        if any(f[0] == s for f in self._frames):
            self.counts['frame_duplicate'] += 1
            return
        self._frames.append((s, self.clock(), frame))
        self._frames.sort(key=lambda f: f[0])
        while len(self._frames) > self.max_frames:
            self._frames.pop(0)
            self.counts['frame_overflow'] += 1

    def pop(self) -> Item | None:
        """The next item that is ready, in stamp order, or None.

        After a jump back in time the previous pass's pending items come first; when they are
        out, ``jumped_back`` is raised and None returned once, so that the consumer resets
        before the new pass.
        """
        if self._tail:
            return self._tail.popleft()
        if self._tail_pending:
            self._tail_pending = False
            self.jumped_back = True
            return None
        now = self.clock()
        frame = self._frames[0] if self._frames else None
        if self._imu:
            s = self._imu[0][0]
            ready = frame is not None and s <= frame[0]
            delay = int(self.image_delay_s * 1e9)
            ahead = self._newest_imu_ns is not None and self._newest_imu_ns - s > delay
            early = frame is None and self._before_next_frame(s)
            if ready or early or (frame is None and ahead) or len(self._imu) > self.max_imu:
                return self._release_imu()
            quiet = frame is None and now - self._imu[0][2] >= self.imu_timeout_s
            if quiet and self._wall_release(now):
                return self._release_imu()
        if frame is not None:
            covered = self._newest_imu_ns is not None and self._newest_imu_ns >= frame[0]
            timed_out = now - frame[1] >= self.imu_timeout_s
            if covered or (timed_out and self._wall_release(now)):
                if not covered:
                    self.counts['frame_timeout'] += 1
                self._frames.pop(0)
                self._mark_frame(frame[0])
                return frame[2]
        return None

    def _before_next_frame(self, stamp_ns: int) -> bool:
        """Whether IMU at ``stamp_ns`` may leave before the next frame: no regular frame can
        come before it (``imu_release_fraction``) and IMU ``imu_reorder_s`` newer is in."""
        last, newest = self._last_frame_ns, self._newest_imu_ns
        if self.imu_release_fraction <= 0 or last is None or len(self._intervals) < 3:
            return False
        if newest is None or newest - stamp_ns < self.imu_reorder_s * 1e9:
            return False
        return stamp_ns - last < self.imu_release_fraction * min(self._intervals)

    def _release_imu(self) -> ImuSample:
        s, _, _, sample = heapq.heappop(self._imu)
        self._imu_stamps.discard(s)
        self._last_imu_ns = s
        self._last_out_ns = s if self._last_out_ns is None else max(self._last_out_ns, s)
        # A frame older than this sample can no longer be processed in order.
        while self._frames and self._frames[0][0] < s:
            self._frames.pop(0)
            self.counts['frame_late'] += 1
        return sample

    def _mark_frame(self, s: int) -> None:
        self._last_frame_ns = s
        self._last_out_ns = s if self._last_out_ns is None else max(self._last_out_ns, s)

    def flush(self) -> list[Item]:
        """Everything pending, in stamp order (IMU first on ties), as at the end of a stream."""
        out: list[Item] = []
        while self._imu or self._frames:
            if self._imu and (not self._frames or self._imu[0][0] <= self._frames[0][0]):
                out.append(self._release_imu())
            else:
                s, _, frame = self._frames.pop(0)
                self._mark_frame(s)
                out.append(frame)
        return out

    def clear(self) -> None:
        """Forget pending items and the stream position (after a reset)."""
        self._tail.clear()
        self._tail_pending = False
        self._forget()

    def _forget(self) -> None:
        self._imu.clear()
        self._imu_stamps.clear()
        self._frames.clear()
        self._last_out_ns = self._last_imu_ns = self._last_frame_ns = self._newest_imu_ns = None
        self._newest_frame_ns = None
        self._intervals.clear()

    @property
    def pending(self) -> tuple[int, int]:
        """(IMU samples, frames) waiting (the previous pass's tail included)."""
        tail_frames = sum(1 for it in self._tail if isinstance(it, StereoFrame))
        return len(self._imu) + len(self._tail) - tail_frames, len(self._frames) + tail_frames
