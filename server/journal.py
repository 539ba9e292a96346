"""Provides the run's append-only journal: every accepted result and every tournament, durably.

A record is ``length (4 bytes, big-endian) | crc32 of the payload (4 bytes) | payload`` with a
msgpack map as payload. Records are appended and fsynced before the results they hold are
acknowledged; several results may share one fsync. Reading stops at the first record whose
length or checksum is wrong (a power cut mid-write, garbage appended): that tail is reported
in one line and cut off, and the run goes on from the last good record.
"""

from __future__ import annotations

import os
import struct
import zlib
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterator

import msgpack

HEADER = struct.Struct(">II")
MAX_RECORD = 1 << 24


@dataclass
class ReadResult:
    records: list[dict[str, Any]]
    good_bytes: int
    bad_tail: int  # bytes after the last good record
    problem: str | None


def _records(data: bytes) -> Iterator[tuple[int, dict[str, Any] | str]]:
    """(end offset, record) for each good record, then (offset, problem) at the first bad one."""
    pos = 0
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
    """Every good record of a journal, and what is wrong with its tail, if anything."""
    data = Path(path).read_bytes() if Path(path).exists() else b""
    records, good, problem = [], 0, None
    for end, item in _records(data):
        if isinstance(item, str):
            problem = item
            break
        records.append(item)
        good = end
    return ReadResult(records, good, len(data) - good, problem)


class Journal:
    """An open journal: `append` buffers records, `sync` writes and fsyncs them.

    Opening checks the file and cuts off a bad tail; `repaired` says what was cut (the caller
    reports it once), and nothing about a bad tail is fatal.
    """

    def __init__(self, path: Path):
        self.path = Path(path)
        found = read(self.path)
        self.records_on_open = found.records
        self.repaired = None
        if found.problem is not None:
            self.repaired = (f"journal {self.path}: {found.problem}; cut off {found.bad_tail} byte(s) after "
                             f"{len(found.records)} good record(s)")
            with open(self.path, "r+b") as f:
                f.truncate(found.good_bytes)
                f.flush()
                os.fsync(f.fileno())
        self._file = open(self.path, "ab")
        self._pending: list[bytes] = []
        self.count = len(found.records)
        self.syncs = 0

    def append(self, record: dict[str, Any]) -> int:
        """Buffers a record; returns its sequence number. Durable only after `sync`."""
        payload = msgpack.packb(record, use_bin_type=True)
        self._pending.append(HEADER.pack(len(payload), zlib.crc32(payload)) + payload)
        self.count += 1
        return self.count

    @property
    def dirty(self) -> bool:
        return bool(self._pending)

    def sync(self) -> None:
        """Writes the buffered records and fsyncs: after this they survive a crash."""
        if not self._pending:
            return
        self._file.write(b"".join(self._pending))
        self._file.flush()
        os.fsync(self._file.fileno())
        self._pending.clear()
        self.syncs += 1

    def close(self) -> None:
        self.sync()
        self._file.close()
