"""The web process's side of the data recorder: the chunks the control process sends
(host.serve.recorder) put together by recording, the newest KEPT kept, read back as arrays
or as pages of JSON (NaN as null, node states by name). Rows are checked as they arrive: a
chunk that does not start where the last one ended counts its missing rows as lost."""

from __future__ import annotations

import json
import math
import threading
from collections import OrderedDict

import numpy as np

from protocol.enums import NodeState
from stewart_common.errors import InputError, JobError

#: Recordings kept (the oldest is forgotten when one more begins).
KEPT = 8
#: Rows a page of JSON holds at most.
PAGE_ROWS = 20_000


class Recorded:
    """One recording as received: `columns`, `rate` (Hz), `start`/`end` (timeline s), the
    chunks (`received` rows), `done` with the control process's own count of the rows it
    `taken` and the `cycles` its window spanned, `reason` ('': the window ended), `lost`: rows
    it took that are not here (between chunks so far; once done, all)."""

    def __init__(self, info: dict) -> None:
        self.number, self.columns, self.rate = info["recording"], info["columns"], info["rate"]
        self.start, self.end = info["start"], info["end"]
        self.chunks: list[np.ndarray] = []
        self.received = 0  # rows here
        self.lost = 0
        self._next = 0  # the row the next chunk should start with
        self.done = False
        self.taken = 0  # rows the control process took
        self.cycles = 0
        self.reason = ""
        self._array: np.ndarray | None = None

    def add(self, first: int, rows: np.ndarray) -> None:
        """A chunk of rows, the first of them row `first` of those the control process took."""
        self.lost += max(0, first - self._next)
        self._next = first + len(rows)
        self.chunks.append(rows)
        self.received += len(rows)
        self._array = None

    def finish(self, event: dict) -> None:
        self.done, self.taken = True, event["rows"]
        self.cycles, self.reason = event["cycles"], event["reason"]
        self.lost = self.taken - self.received

    def array(self) -> np.ndarray:
        """Every row received (rows, columns)."""
        if self._array is None:
            self._array = np.concatenate(self.chunks) if self.chunks else np.empty((0, len(self.columns)))
            self.chunks = [self._array]
        return self._array

    def arrays(self) -> dict[str, np.ndarray]:
        """{column: (rows,)}: floats, node states as names ('?' unknown)."""
        data = self.array()
        return {
            name: _state_names(data[:, k]) if name.startswith("state") else data[:, k]
            for k, name in enumerate(self.columns)
        }

    def summary(self) -> dict:
        return {
            "recording": self.number,
            "columns": self.columns,
            "rate": self.rate,
            "start": self.start,
            "end": self.end,
            "complete": self.done,
            "rows": self.received,
            "cycles": self.cycles,
            "lost": self.lost,
            "reason": self.reason,
        }

    def page(self, first: int, count: int) -> dict:
        """The summary and rows [first, first + count) as {column: [values]}, NaN as null."""
        rows = self.array()[first : first + count]
        data = {}
        for k, name in enumerate(self.columns):
            values = rows[:, k]
            if name.startswith("state"):
                data[name] = _state_names(values).tolist()
            else:
                data[name] = [None if math.isnan(v) else v for v in values.tolist()]
        return {**self.summary(), "first": first, "data": data}


def page_json(page: dict) -> bytes:
    """A page (Recordings.page) as JSON, one json.dumps call per column: in one call a page of
    20 000 rows of 58 signals is 0.6 s of encoding without a release of the GIL, in which the
    web process answers nothing (a stream's points wait, and a stream may time out)."""
    encode = json.JSONEncoder(allow_nan=False, separators=(",", ":")).encode
    head = encode({key: value for key, value in page.items() if key != "data"})
    columns = ",".join(f"{encode(name)}:{encode(values)}" for name, values in page["data"].items())
    return f'{head[:-1]},"data":{{{columns}}}}}'.encode()


def _state_names(codes: np.ndarray) -> np.ndarray:
    names = {float(state.value): state.name for state in NodeState}
    return np.array([names.get(float(code), "?") for code in codes], dtype=object)


class Recordings:
    """The recordings by number; `take(event)` from the bridge's receiving thread."""

    def __init__(self) -> None:
        self._by_number: OrderedDict[int, Recorded] = OrderedDict()
        self._changed = threading.Condition()

    def take(self, event: dict) -> None:
        with self._changed:
            number = event["recording"]
            if event.get("begin"):
                self._by_number[number] = Recorded(event)
                while len(self._by_number) > KEPT:
                    self._by_number.popitem(last=False)
            elif number in self._by_number:
                recording = self._by_number[number]
                if event.get("done"):
                    recording.finish(event)
                else:
                    recording.add(event["first"], event["rows"])
            self._changed.notify_all()

    def get(self, number) -> Recorded:
        with self._changed:
            if number not in self._by_number:
                raise InputError(
                    f"recording: no recording {number!r} (kept: {', '.join(map(str, self._by_number)) or 'none'})"
                )
            return self._by_number[number]

    def wait(self, number, timeout: float) -> Recorded:
        """The recording once it is complete; JobError if it is not within `timeout` s."""
        recording = self.get(number)
        with self._changed:
            if not self._changed.wait_for(lambda: recording.done, timeout):
                raise JobError(f"recording {number}: not complete after {timeout:g} s")
        return recording

    def arrays(self, number) -> dict[str, np.ndarray]:
        with self._changed:
            return self.get(number).arrays()

    def page(self, number, first: int, count: int) -> dict:
        if not (0 <= first and 0 < count <= PAGE_ROWS):
            raise InputError(
                f"start, count: expected start >= 0 and count 1..{PAGE_ROWS}, got {first}, {count}"
            )
        with self._changed:
            return self.get(number).page(first, count)
