"""Independent segments of a motion, and the forked workers that solve them at once."""

from __future__ import annotations

import gc
import operator
import os
import sys

import numpy as np

from shoulder.errors import ShoulderError
from shoulder.loadsharing.options import Options

SEGMENT_FRAMES = 128
"""The longest segment (frames); a segment's kinematics, paths and Hill forces are held in memory together."""


def segments(n_frames: int) -> list[range]:
    """The independent segments a motion of ``n_frames`` is solved in, whatever the number of workers.

    Each segment starts afresh: its QPs re-initialised and, with the clearance law, its first frame from
    the ideal solution (as the motion's first does). An even count of near-equal segments of at most ``SEGMENT_FRAMES`` frames, so that
    two workers get equal shares.
    """
    count = -(-n_frames // SEGMENT_FRAMES)
    count += count % 2 if count > 1 else 0
    bounds = np.linspace(0, n_frames, count + 1).round().astype(int)
    return [range(int(a), int(b)) for a, b in zip(bounds[:-1], bounds[1:])]


def worker_count(options: Options, n_segments: int) -> int:
    import multiprocessing

    if options.workers is not None:
        try:
            wanted = operator.index(options.workers) if not isinstance(options.workers, bool) else 0
        except TypeError:
            wanted = 0
        if wanted < 1:
            raise ValueError(f"Options.workers={options.workers!r}: use a whole number ≥ 1, or None for every core")
    elif multiprocessing.parent_process() is not None:
        wanted = 1  # already a worker of some pool: its siblings have the other cores
    else:
        wanted = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    if not sys.platform.startswith("linux") or multiprocessing.current_process().daemon:
        return 1
    return max(1, min(wanted, n_segments))


class Worker:
    """A forked process that solves some segments of a study and sends back their per-frame arrays."""

    def __init__(self, study, assigned: list[range]):
        import multiprocessing

        ctx = multiprocessing.get_context("fork")
        self.frames = [k for segment in assigned for k in segment]
        self.done = ctx.RawValue("l", 0)  # frames solved so far, for the progress bar
        self._conn, child_end = ctx.Pipe(duplex=False)
        self._process = ctx.Process(target=work, args=(study, assigned, child_end, self.done), daemon=True)
        # The worker shares this process's pages until it writes them. Frozen, the objects made so far are
        # left out of the collector's passes, which would otherwise touch (and so copy) all of them.
        freeze = gc.get_freeze_count() == 0  # (not when the caller froze objects of its own)
        if freeze:
            gc.freeze()
        try:
            self._process.start()
        finally:
            if freeze:
                gc.unfreeze()
        child_end.close()

    def collect(self, study, progress) -> None:
        """Wait for the segments, store their arrays into ``study``; re-raise what the worker raised."""
        while not self._conn.poll(0.1):  # (a worker that dies closes the pipe: poll is then True too)
            if progress is not None:
                progress.refresh()
        try:
            kind, payload = self._conn.recv()
        except EOFError:
            self._process.join()
            raise ShoulderError(
                f"the load-sharing worker for frames {self.frames[0]}-{self.frames[-1]} died (exit code "
                f"{self._process.exitcode}); Options(workers=1) solves every frame in this process"
            ) from None
        if kind == "error":
            raise payload
        study.store(self.frames, payload)
        if progress is not None:
            progress.refresh()

    def stop(self) -> None:
        if self._process.is_alive():
            self._process.terminate()
        self._process.join()
        self._conn.close()


def work(study, assigned, conn, done) -> None:
    """A worker's body: solve the segments, send ("ok", arrays) or ("error", the exception)."""
    try:
        study.run(assigned, _Counter(done))
        message = ("ok", study.take([k for segment in assigned for k in segment]))
    except BaseException as exc:  # sent to the parent, which raises it
        message = ("error", exc)
    try:
        conn.send(message)
    except Exception as exc:  # an exception that cannot be pickled
        conn.send(("error", ShoulderError(f"{type(message[1]).__name__}: {message[1]} ({exc})")))
    conn.close()


class _Counter:
    """A worker's side of the progress bar: frames solved, in shared memory."""

    def __init__(self, value):
        self.value = value

    def update(self, n: int) -> None:
        self.value.value += n


class Progress:
    """This process's frames and the workers' counts, on one bar."""

    def __init__(self, bar, workers):
        self.bar, self.workers, self.own = bar, workers, 0

    def update(self, n: int) -> None:
        self.own += n
        self.refresh()

    def refresh(self) -> None:
        total = self.own + sum(w.done.value for w in self.workers)
        if total != self.bar.n:
            self.bar.update(total - self.bar.n)



def progress_bar(total, label):
    try:
        from tqdm.auto import tqdm
    except ImportError:  # tqdm is an optional extra
        return None
    return tqdm(total=total, desc=label, unit="frame", leave=False)

