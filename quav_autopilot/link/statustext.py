"""STATUSTEXT out: a text as one message, or chunked (MAVLink 2 id/chunk_seq) when longer than 50 bytes."""
from __future__ import annotations

from .mavlink_ids import UINT16_MAX


class StatusText:
    def __init__(self, mav) -> None:
        self._mav = mav
        self._id = 0

    def __call__(self, text: str, severity: int) -> list:
        data = text.encode("utf-8", errors="replace")
        if len(data) <= 50:
            return [self._mav.statustext_encode(severity, data)]
        self._id = self._id % UINT16_MAX + 1
        chunks = [data[i:i + 50] for i in range(0, len(data), 50)]
        if len(chunks[-1]) == 50:
            chunks.append(b"")         # the last chunk must carry the terminating NUL
        return [self._mav.statustext_encode(severity, c, self._id, i) for i, c in enumerate(chunks)]
