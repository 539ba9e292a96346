"""Provides the run's append-only journal: every accepted result and every tournament, durably.

A record is ``length (4 bytes, big-endian) | crc32 of the payload (4 bytes) | payload`` with a
msgpack map as payload. Records are appended and fsynced before the results they hold are
acknowledged; several results may share one fsync. A record whose length or checksum is wrong
(a power cut mid-write, garbage appended, a flipped byte) ends the good records; reading goes on
at the next byte where a whole record with a good checksum starts (`salvage`), and a `Lost`
record holds the damaged one's place. A resume keeps the records after the damage when they
replay (`runner.resume_run`); otherwise the tail is cut. Either way the damaged tail is first
copied aside (``journal.bin.damaged-N``) and the resume says at WARNING what it kept.
"""

from __future__ import annotations

import os
import struct
import threading
import zlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterator

import msgpack

from evofarm.common.errors import EvofarmError

from .records import Lost

HEADER = struct.Struct(">II")
MAX_RECORD = 1 << 24


@dataclass
class ReadResult:
    records: list[dict[str, Any]]
    good_bytes: int
    bad_tail: int  # bytes after the last good record
    problem: str | None
    salvaged: list[dict[str, Any]] = field(default_factory=list)  # the records after the damage, `Lost` in each gap

    @property
    def lost(self) -> int:
        """Damaged records among the salvaged ones."""
        return sum(1 for r in self.salvaged if r.get("k") == Lost.KIND)


def _records(data: bytes, pos: int = 0) -> Iterator[tuple[int, dict[str, Any] | str]]:
    """(end offset, record) for each good record from ``pos``, then (offset, problem) at the first bad one."""
    while pos < len(data):
        if len(data) - pos < HEADER.size:
            yield pos, f"torn record header at byte {pos}"
            return
        length, crc = HEADER.unpack_from(data, pos)
        if length > MAX_RECORD or pos + HEADER.size + length > len(data):
            yield pos, f"record at byte {pos} claims {length} bytes, {len(data) - pos - HEADER.size} remain"
            return
        payload = data[pos + HEADER.size : pos + HEADER.size + length]
        if zlib.crc32(payload) != crc:
            yield pos, f"checksum mismatch in the record at byte {pos}"
            return
        try:
            record = msgpack.unpackb(payload, raw=False, strict_map_key=False)
        except Exception as err:
            yield pos, f"unreadable record at byte {pos} ({err})"
            return
        if not isinstance(record, dict):
            yield pos, f"record at byte {pos} is not a map"
            return
        pos += HEADER.size + length
        yield pos, record


def read(path: Path) -> ReadResult:
    """Every good record of a journal, what is wrong with its tail, if anything, and the records
    found after the damage."""
    data = Path(path).read_bytes() if Path(path).exists() else b""
    records, good, problem = [], 0, None
    for end, item in _records(data):
        if isinstance(item, str):
            problem = item
            break
        records.append(item)
        good = end
    salvaged = salvage(data, good) if problem is not None else []
    return ReadResult(records, good, len(data) - good, problem, salvaged)


def _resync(data: bytes, start: int) -> int | None:
    """The first offset from ``start`` where a whole record with a good checksum starts."""
    for pos in range(start, len(data) - HEADER.size + 1):
        length, crc = HEADER.unpack_from(data, pos)
        if length == 0 or length > MAX_RECORD or pos + HEADER.size + length > len(data):
            continue
        payload = data[pos + HEADER.size : pos + HEADER.size + length]
        if zlib.crc32(payload) != crc:
            continue
        try:
            record = msgpack.unpackb(payload, raw=False, strict_map_key=False)
        except Exception:
            continue
        if isinstance(record, dict) and "k" in record:
            return pos
    return None


def salvage(data: bytes, bad: int) -> list[dict[str, Any]]:
    """The records after a damaged one at byte ``bad``: reading resumes where the next whole record
    with a good checksum starts, a `Lost` record in each gap; nothing when none follows (a torn
    tail: a power cut mid-write)."""
    out: list[dict[str, Any]] = []
    while (at := _resync(data, bad + 1)) is not None:
        out.append(Lost(at - bad).record())
        bad = None
        for end, item in _records(data, at):
            if isinstance(item, str):
                bad = end
                break
            out.append(item)
        if bad is None:
            break
    return out


def keep_damaged(path: Path, good_bytes: int) -> Path:
    """Copies a journal's bytes after ``good_bytes`` to a new ``<journal>.damaged-N``, fsynced:
    nothing is thrown away, a person can look at it."""
    path = Path(path)
    n = 1
    while (aside := path.with_name(f"{path.name}.damaged-{n}")).exists():
        n += 1
    with open(path, "rb") as src, open(aside, "wb") as dst:
        src.seek(good_bytes)
        dst.write(src.read())
        dst.flush()
        os.fsync(dst.fileno())
    return aside


def frame(record: dict[str, Any]) -> bytes:
    """A record as the journal holds it."""
    payload = msgpack.packb(record, use_bin_type=True)
    return HEADER.pack(len(payload), zlib.crc32(payload)) + payload


def rewrite(path: Path, records: list[dict[str, Any]]) -> None:
    """Replaces a journal by these records at once (a new file fsynced, then renamed over it)."""
    path = Path(path)
    tmp = path.with_name(path.name + ".rewrite")
    with open(tmp, "wb") as f:
        f.write(b"".join(frame(r) for r in records))
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)
    fd = os.open(path.parent, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


RETRY_FIRST_S = 0.1  # a failed write is tried again after this, doubling up to RETRY_MAX_S
RETRY_MAX_S = 5.0


class JournalError(EvofarmError):
    """The journal's records cannot be written now (disk full, an I/O error)."""


class Journal:
    """An open journal: `append` buffers records, a sync makes them durable.

    Opening checks the file and cuts off a bad tail; `repaired` says what was cut (the caller
    reports it once), and nothing about a bad tail is fatal.

    With `start_syncing`, a thread writes and fsyncs whatever has accumulated, again and again
    (group commit): appends never wait for the disk, and `durable` tells how many records are
    safe; `on_durable` is called after each fsync.
    """

    def __init__(self, path: Path):
        self.path = Path(path)
        found = read(self.path)
        self.records_on_open = found.records
        self.repaired = None
        if found.problem is not None:
            kept = keep_damaged(self.path, found.good_bytes)
            self.repaired = (f"journal {self.path}: {found.problem}; kept {len(found.records)} good record(s) "
                             f"(bytes 0-{found.good_bytes}); the {found.bad_tail} byte(s) after them moved to {kept}")
            with open(self.path, "r+b") as f:
                f.truncate(found.good_bytes)
                f.flush()
                os.fsync(f.fileno())
        # Unbuffered: after a failed write nothing of it stays in a buffer to be written later.
        self._fd = os.open(self.path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
        self._size = os.fstat(self._fd).st_size  # bytes on disk, fsynced
        self.error: str | None = None  # why the last write failed (disk full, ...); None while it works
        self._pending: list[bytes] = []
        self.count = len(found.records)  # records appended (durable or not)
        self.durable = self.count  # records on disk
        self.syncs = 0
        self._cond = threading.Condition()
        self._thread: threading.Thread | None = None
        self._closing = False
        self.on_durable = None
        self._window = 0.0  # see start_syncing
        self._urgent = False  # a sync() waits: write now

    def append(self, record: dict[str, Any]) -> int:
        """Buffers a record; returns its sequence number (durable once `durable` reaches it)."""
        return self.extend((record,))

    def extend(self, records) -> int:
        """Buffers records in order; returns the last one's sequence number. The syncing thread
        waits only while nothing is buffered: it is woken for the first records, not for each."""
        framed = [frame(record) for record in records]  # joined once when written
        with self._cond:
            if framed:
                if not self._pending:
                    self._cond.notify()
                self._pending.extend(framed)
                self.count += len(framed)
            return self.count

    @property
    def dirty(self) -> bool:
        return self.durable < self.count

    def _write_pending(self) -> bool:
        """Writes and fsyncs what is buffered now (called with no lock held). A write that fails
        (disk full, an I/O error) is cut off the file and its records go back to the front of the
        buffer, to be written again: returns False, with `error` saying why."""
        with self._cond:
            chunk, upto = b"".join(self._pending), self.count
            self._pending.clear()
        if chunk:
            try:
                view = memoryview(chunk)
                while view:
                    view = view[os.write(self._fd, view):]
                os.fsync(self._fd)
            except OSError as err:
                try:
                    os.ftruncate(self._fd, self._size)  # what part of it reached the file counts for nothing
                except OSError:
                    pass  # a torn tail is cut at the next open
                with self._cond:
                    self._pending.insert(0, chunk)
                    self.error = f"{err.strerror or err} ({self.path})"
                    self._cond.notify_all()
                return False
            self._size += len(chunk)
            self.syncs += 1
        with self._cond:
            self.durable = max(self.durable, upto)
            self.error = None
            self._cond.notify_all()
        return True

    def start_syncing(self, on_durable=None, window_s: float = 0.0) -> None:
        """Starts the syncing thread. With ``window_s``, an fsync waits that long after the
        first record it will hold, so that records arriving meanwhile share it (an fsync costs
        ~180 µs of CPU here; `sync` does not wait)."""
        self.on_durable, self._window = on_durable, window_s
        self._thread = threading.Thread(target=self._run, name="journal-sync", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        backoff = 0.0
        while True:
            with self._cond:
                while not self._pending and not self._closing:
                    self._cond.wait()
                if self._closing and (not self._pending or self.error):
                    return
                if backoff:  # the last write failed: try again later (space may come back)
                    self._cond.wait_for(lambda: self._closing, backoff)
                elif self._window > 0.0:
                    self._cond.wait_for(lambda: self._urgent or self._closing, self._window)
                self._urgent = False
            ok = self._write_pending()
            backoff = 0.0 if ok else min(RETRY_MAX_S, max(RETRY_FIRST_S, 2 * backoff))
            if self.on_durable is not None:
                self.on_durable()

    def sync(self) -> None:
        """Returns once every record appended so far is on disk.

        Raises:
            JournalError: the records cannot be written now (`error` says why); they stay
                buffered, and the syncing thread keeps trying.
        """
        if self._thread is None:
            if not self._write_pending():
                raise JournalError(self.error)
            return
        with self._cond:
            target = self.count
            self._urgent = True
            self._cond.notify_all()
            while self.durable < target:
                if self.error is not None:
                    raise JournalError(self.error)
                self._cond.wait(1.0)

    @property
    def unwritten(self) -> int:
        """Records appended but not on disk."""
        return self.count - self.durable

    def close(self) -> None:
        """Writes what is buffered and closes; what cannot be written then is left out (said by
        the caller: `unwritten`), the file ending at its last good record."""
        try:
            self.sync()
        except JournalError:
            pass
        if self._thread is not None:
            with self._cond:
                self._closing = True
                self._cond.notify_all()
            self._thread.join(5)
            self._thread = None
        os.close(self._fd)
