"""Undo / redo of the app's project (plain, no Streamlit).

The project (:func:`rectify.app.state.new_project`) is the one source of truth of the
app. :class:`History` keeps snapshots of what the user edits -- the settings, each
facade's points, lines, distances, elements, camera, photo -- and not what only
follows the eye (the loupe, the pending click). Snapshots share the photo and
calibration bytes (immutable), so 100 steps cost little memory.

What is autosaved, and where, is :mod:`rectify.app.autosave`.
"""

from __future__ import annotations

import copy

#: Facade fields that are not edits of the user's data (undo does not step through them).
VOLATILE = ("loupe", "view", "pending", "photo_token", "line_start", "next", "last_marked")
HISTORY_STEPS = 100


def snapshot(project: dict) -> dict:
    """The user's data of ``project`` (a deep copy; bytes shared)."""
    return {
        "name": project["name"],
        "settings": copy.deepcopy(project["settings"]),
        "building_toml": project.get("building_toml") or "",
        "facades": {
            fid: {k: copy.deepcopy(v) for k, v in f.items() if k not in VOLATILE}
            for fid, f in project["facades"].items()
        },
    }


#: Facade fields that do not change what rectifying the facade gives (its epoch review).
NOT_RECTIFIED = ("epoch",)


def rectify_inputs(project: dict, fid: str) -> dict:
    """What rectifying facade ``fid`` depends on: its user data but the epoch review, and the
    settings (a deep copy; bytes shared). Kept with its result, so that an undo, redo or load
    that gives these back keeps the result, and one that changes them drops it."""
    f = project["facades"][fid]
    skip = VOLATILE + NOT_RECTIFIED
    return {
        "settings": copy.deepcopy(project["settings"]),
        "facade": {k: copy.deepcopy(v) for k, v in f.items() if k not in skip},
    }


def still_valid(results: dict, project: dict) -> dict:
    """The entries of ``results`` (facade id -> a result with its ``inputs``) whose facade still
    has the inputs it was rectified from."""
    facades = project["facades"]
    return {k: r for k, r in results.items() if k in facades and r.get("inputs") == rectify_inputs(project, k)}


def restore(project: dict, snap: dict) -> None:
    """Put snapshot ``snap`` back into ``project`` in place; the loupe and pending click of
    facades that still exist are kept, the current facade too when it still exists."""
    project["name"], project["building_toml"] = snap["name"], snap["building_toml"]
    project["settings"] = copy.deepcopy(snap["settings"])
    old = project["facades"]
    project["facades"] = {}
    for fid, data in snap["facades"].items():
        f = copy.deepcopy(data)
        for k in VOLATILE:
            f[k] = old[fid].get(k) if fid in old else None
        project["facades"][fid] = f
    if project.get("current") not in project["facades"]:
        project["current"] = next(iter(project["facades"]), None)


class History:
    """Undo / redo over snapshots of a project (at most ``steps`` back)."""

    def __init__(self, steps: int = HISTORY_STEPS):
        self.steps = int(steps)
        self.past: list[dict] = []
        self.future: list[dict] = []

    def record(self, project: dict) -> bool:
        """Take a snapshot when the project differs from the last one; True if it did.

        A new edit clears the redo steps."""
        snap = snapshot(project)
        if self.past and self.past[-1] == snap:
            return False
        self.past.append(snap)
        del self.past[: -(self.steps + 1)]
        self.future.clear()
        return True

    @property
    def can_undo(self) -> bool:
        return len(self.past) > 1

    @property
    def can_redo(self) -> bool:
        return bool(self.future)

    def undo(self, project: dict) -> bool:
        """Back to the previous snapshot (False when there is none)."""
        if not self.can_undo:
            return False
        self.future.append(self.past.pop())
        restore(project, self.past[-1])
        return True

    def redo(self, project: dict) -> bool:
        """Forward again after an undo (False when there is nothing to redo)."""
        if not self.future:
            return False
        self.past.append(self.future.pop())
        restore(project, self.past[-1])
        return True

    def reset(self, project: dict) -> None:
        """Start the history afresh at ``project`` (after loading another project)."""
        self.past, self.future = [snapshot(project)], []
