"""The error every malformed dataset raises: it names the file and the field."""
from __future__ import annotations

from pathlib import Path


class DatasetError(ValueError):
    """A dataset's files or fields are wrong. `str()` reads 'FILE: FIELD: what is wrong'."""

    def __init__(self, path: str | Path, field: str | None, message: str):
        self.path = Path(path)
        self.field = field
        self.message = message
        where = f"{self.path}: {field}" if field else f"{self.path}"
        super().__init__(f"{where}: {message}")
