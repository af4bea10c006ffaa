"""DIR/results.jsonl: one line per finished run, appended as it finishes, read back to resume.

A line is ``{"run_id", "course", "seed", "config", "verdict", "attempts", "workers", "result"}``.
A line cut off by a kill (the last one) is ignored with a warning, so the run
is walked again; any other bad line is an error naming its line number (the
file is not the campaign's). DIR/campaign.json pins the campaign the folder
holds: the same command continues it, another campaign is refused.
"""

from __future__ import annotations

import json
import logging
import os
from pathlib import Path
from typing import Any

from hil.campaign.errors import CampaignError

log = logging.getLogger(__name__)

RESULTS_FILE = "results.jsonl"
IDENTITY_FILE = "campaign.json"


class ResultStore:
    """The finished runs of one campaign folder (``done``: run id → line)."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.done: dict[str, dict[str, Any]] = {}
        if path.is_file():
            self._read()

    def _read(self) -> None:
        lines = self.path.read_text(encoding="utf-8").splitlines()
        for n, line in enumerate(lines, 1):
            if not line.strip():
                continue
            try:
                row = json.loads(line)
                run_id = row["run_id"]
            except (json.JSONDecodeError, KeyError, TypeError):
                if n == len(lines):
                    log.warning("%s: line %d is cut off (a killed campaign): that run is walked again", self.path, n)
                    continue
                raise CampaignError(f"{self.path}: line {n} is not a campaign result") from None
            self.done[run_id] = row

    def add(self, row: dict[str, Any]) -> None:
        """Append one finished run (flushed and synced: a kill loses at most the line being written)."""
        self.path.parent.mkdir(parents=True, exist_ok=True)
        text = json.dumps(row, sort_keys=True)
        with open(self.path, "a+b") as f:
            f.seek(0)
            data = f.read()
            if data and not data.endswith(b"\n"):  # a line cut off by a kill: dropped (its run is walked again)
                f.truncate(data.rfind(b"\n") + 1)
            f.write((text + "\n").encode("utf-8"))
            f.flush()
            os.fsync(f.fileno())
        self.done[row["run_id"]] = row


def pin_identity(folder: Path, identity: dict[str, Any]) -> None:
    """Write DIR/campaign.json, or check it names the same campaign (CampaignError if not)."""
    path = folder / IDENTITY_FILE
    if path.is_file():
        try:
            old = json.loads(path.read_text(encoding="utf-8"))
        except json.JSONDecodeError:
            raise CampaignError(f"{path} is not a campaign's identity file") from None
        if old != identity:
            changed = sorted(k for k in set(old) | set(identity) if old.get(k) != identity.get(k))
            raise CampaignError(f"{folder} holds another campaign (differs in {', '.join(changed)}): "
                                "give a new --out folder")
        return
    folder.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(identity, indent=2, sort_keys=True) + "\n", encoding="utf-8")
