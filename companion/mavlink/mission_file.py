"""The stored mission kept across restarts, as ArduPilot keeps its mission in storage.

Beside the parameter file (wallclimb-params.json -> wallclimb-params.mission.json), written
whole to a temporary file, flushed and renamed into place, so a power cut leaves the old
mission or the new one, never half of either. A file that cannot be read or whose items the
vehicle would refuse now (a parameter changed in between) is ignored with a warning: the
vehicle starts with no mission rather than a wrong one.
"""

from __future__ import annotations

import json
import os
from dataclasses import asdict, fields
from pathlib import Path
from typing import Callable

from mission.items import MissionItem

VERSION = 1


def mission_path_for(param_path: str | Path | None) -> Path | None:
    if not param_path:
        return None
    p = Path(param_path)
    return p.with_name(p.stem + ".mission.json")


class MissionFile:
    def __init__(self, path: Path, warn: Callable[[str], None] = lambda text: None,
                 what: str = "mission") -> None:
        self.path, self.warn, self.what = path, warn, what  # what: "mission" or "fence"

    def save(self, items: list[MissionItem]) -> None:
        tmp = self.path.with_suffix(self.path.suffix + ".tmp")
        try:
            with open(tmp, "w", encoding="utf-8") as f:
                json.dump({"version": VERSION, "items": [asdict(it) for it in items]}, f)
                f.flush()
                os.fsync(f.fileno())
            os.replace(tmp, self.path)
        except OSError as e:  # a full or read-only disk: it stays in memory
            self.warn(f"{self.what} not saved to {self.path}: {e}")

    def load(self, check: Callable[[list[MissionItem]], object]) -> list[MissionItem]:
        """The saved items, checked by ``check`` (raises to refuse), or [] with a warning."""
        if not self.path.exists():
            return []
        try:
            doc = json.loads(self.path.read_text(encoding="utf-8"))
            if doc.get("version") != VERSION:
                raise ValueError(f"version {doc.get('version')!r}")
            names = {f.name for f in fields(MissionItem)}
            items = [MissionItem(**{k: v for k, v in d.items() if k in names}) for d in doc["items"]]
            check(items)
        except Exception as e:  # noqa: BLE001 - any bad file: start without it, and say why
            self.warn(f"saved {self.what} {self.path} ignored: {e}")
            return []
        return items
