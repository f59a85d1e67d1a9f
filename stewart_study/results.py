"""DIR/results.csv: one row per sample, appended and flushed as each sample finishes, so a
study killed at any moment loses at most the samples in flight; DIR/spec.json: what defines
the samples, so that --resume continues only the study that made the file. Numbers are
written in full precision (Python's repr: they read back bit for bit)."""

from __future__ import annotations

import csv
import io
import json
import math
import os
from pathlib import Path

from stewart_common.errors import InputError
from stewart_common.files import atomic_write_text, read_text

RESULTS, SPEC = "results.csv", "spec.json"


def read_rows(path: str | os.PathLike) -> tuple[list[str], list[dict]]:
    """(header, rows) of a results file, each row column -> text; a last line cut short (the
    study killed while writing it) is left out. InputError naming the file and the line of a
    row of the wrong length elsewhere."""
    path = Path(path)
    text = read_text(path)
    complete = text if text.endswith("\n") else text[: text.rfind("\n") + 1]
    table = list(csv.reader(io.StringIO(complete)))
    if not table:
        raise InputError(f"{path}: empty, expected a header row (sample,seed,...)")
    header = table[0]
    rows = []
    for line, cells in enumerate(table[1:], start=2):
        if len(cells) != len(header):
            raise InputError(f"{path}: line {line}: {len(cells)} values for {len(header)} columns")
        rows.append(dict(zip(header, cells)))
    return header, rows


def number(text: str) -> float:
    """A results cell as a float ('' and 'nan' are NaN)."""
    try:
        return float(text) if text else math.nan
    except ValueError:
        return math.nan


class ResultsFile:
    """The results of a study in folder `out`: `done`, the samples already in the file
    (those a --resume skips). Without `resume` an existing results file is refused (it is
    not overwritten); with it, the file must have `columns` and spec.json `spec` (the
    study's StudySpec.to_json()), else an InputError says what differs."""

    def __init__(self, out: Path, columns: tuple[str, ...], spec: dict, resume: bool) -> None:
        self.path, self.columns = out / RESULTS, columns
        spec_path = out / SPEC
        self.done: set[int] = set()
        if self.path.exists() and not resume:
            raise InputError(f"{self.path}: exists (give --resume to continue that study, or another --out)")
        if resume and self.path.exists():
            header, rows = read_rows(self.path)
            if tuple(header) != columns:
                raise InputError(
                    f"{self.path}: header: its columns are not this study's ({','.join(header[:6])},...)"
                )
            if not spec_path.exists() or json.loads(read_text(spec_path)) != json.loads(json.dumps(spec)):
                raise InputError(
                    f"{spec_path}: not this study's spec (world, duration, seed or parameters differ)"
                )
            self.done = {int(row["sample"]) for row in rows}
            self._truncate_to(len(rows))
        else:
            atomic_write_text(spec_path, json.dumps(spec, indent=1) + "\n")
            atomic_write_text(self.path, _line(columns))
        try:
            self._file = self.path.open("a", newline="", encoding="utf-8")
        except OSError as exc:
            raise InputError(f"{self.path}: cannot write: {exc.strerror or exc}") from None

    def _truncate_to(self, rows: int) -> None:
        """Cut a last line the study was killed while writing (read_rows left it out)."""
        text = self.path.read_text(encoding="utf-8")
        lines = text.splitlines(keepends=True)[: rows + 1]
        if sum(map(len, lines)) != len(text):
            with self.path.open("r+", encoding="utf-8") as handle:
                handle.truncate(len("".join(lines).encode("utf-8")))

    def append(self, row: dict) -> None:
        """One sample's row, written and flushed to the operating system."""
        self._file.write(_line(tuple(row[column] for column in self.columns)))
        self._file.flush()
        self.done.add(int(row["sample"]))

    def close(self) -> None:
        self._file.close()

    def __enter__(self) -> ResultsFile:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _line(values) -> str:
    buffer = io.StringIO()
    csv.writer(buffer, lineterminator="\n").writerow([repr(v) if isinstance(v, float) else v for v in values])
    return buffer.getvalue()
