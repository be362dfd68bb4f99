"""The one error type of the missions package: every problem names the file, the line and the field."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path


@dataclass(frozen=True, slots=True)
class Issue:
    """One problem in one file. ``line`` is 1-based (None when the file could not be read at all)."""

    path: str
    line: int | None
    field: str
    message: str

    def __str__(self) -> str:
        where = f"{self.path}:{self.line}" if self.line is not None else self.path
        return f"{where}: {self.field}: {self.message}" if self.field else f"{where}: {self.message}"


class MissionError(ValueError):
    """A mission or .waypoints file is missing, malformed or asks for something impossible.

    ``issues`` lists every problem found (all of them, so a user fixes a file in one pass); the message is
    one ``file:line: field: text`` per issue.
    """

    def __init__(self, issues: list[Issue] | Issue) -> None:
        self.issues: list[Issue] = [issues] if isinstance(issues, Issue) else list(issues)
        if not self.issues:
            raise ValueError("MissionError needs at least one issue")
        super().__init__("\n".join(str(i) for i in self.issues))

    @classmethod
    def single(cls, path: str | Path, line: int | None, field: str, message: str) -> "MissionError":
        return cls(Issue(str(path), line, field, message))

    @property
    def path(self) -> str:
        return self.issues[0].path

    @property
    def line(self) -> int | None:
        return self.issues[0].line

    @property
    def field(self) -> str:
        return self.issues[0].field
