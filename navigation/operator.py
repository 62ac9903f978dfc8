"""Operator commands (`/operator/command`) from two sources: a scriptable operator (the
`[[operator]]` entries of an injection timeline, for tests and missions) and a live
JSON-lines channel, a file or named pipe with one command per line:

    {"mode": "autonomous"}
    {"mode": "safeguarded_teleop", "t_ns": 996150000000000000}

A line without `t_ns` takes the mission time at which it is read.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

from sunsync.datasets.errors import OperatorCommandError
from sunsync.datasets.injection import OperatorStep
from sunsync.datasets.records import AutonomyMode, OperatorCommand

NS_PER_S = 1_000_000_000


class ScriptedOperator:
    """Plays timeline steps (mission seconds) as commands once their time has come."""

    def __init__(self, steps: tuple[OperatorStep, ...], start_ns: int) -> None:
        self._due = sorted(
            (start_ns + round(s.at_s * NS_PER_S), s.mode) for s in steps
        )  # (t_ns, mode)
        self._next = 0

    def next_ns(self) -> int | None:
        """When the next command is due (a world step should end there)."""
        return self._due[self._next][0] if self._next < len(self._due) else None

    def poll(self, until_ns: int) -> list[OperatorCommand]:
        out = []
        while self._next < len(self._due) and self._due[self._next][0] <= until_ns:
            t, mode = self._due[self._next]
            out.append(OperatorCommand(t, requested_mode=mode))
            self._next += 1
        return out


def parse_command(line: str, now_ns: int, source: str) -> OperatorCommand:
    """One JSON line -> a command; errors name the source, the line and the fix."""
    try:
        doc = json.loads(line)
    except json.JSONDecodeError as exc:
        raise OperatorCommandError(f"{source}: {line!r} is not JSON ({exc})") from None
    if not isinstance(doc, dict) or "mode" not in doc:
        raise OperatorCommandError(f'{source}: {line!r} needs a "mode" field')
    try:
        mode = AutonomyMode(doc["mode"])
    except ValueError:
        choices = [m.value for m in AutonomyMode]
        raise OperatorCommandError(
            f"{source}: mode {doc['mode']!r} is not one of {choices}"
        ) from None
    t = doc.get("t_ns", now_ns)
    if isinstance(t, bool) or not isinstance(t, int):
        raise OperatorCommandError(f"{source}: t_ns {t!r} must be integer nanoseconds (UTC)")
    return OperatorCommand(t, requested_mode=mode)


class JsonLinesChannel:
    """A live command channel: reads whatever complete lines have arrived, without
    blocking (a pipe is opened non-blocking; a file is read from where it left off)."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        if not self.path.exists():
            raise OperatorCommandError(
                f"operator channel {self.path} does not exist; create the file or a named pipe"
            )
        fd = os.open(self.path, os.O_RDONLY | os.O_NONBLOCK)
        self._file = os.fdopen(fd, "rb", buffering=0)
        self._partial = b""

    def poll(self, now_ns: int) -> list[OperatorCommand]:
        try:
            data = self._file.read() or b""
        except BlockingIOError:
            data = b""
        self._partial += data
        *lines, self._partial = self._partial.split(b"\n")
        return [
            parse_command(raw.decode("utf-8"), now_ns, str(self.path))
            for raw in lines
            if raw.strip()
        ]

    def close(self) -> None:
        self._file.close()
