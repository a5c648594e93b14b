"""The editor's single source of truth: the current world behind a lock.

Every change goes through :meth:`EditorState.apply`, which validates the new
world by every rule of a v1 file (:func:`cdviz.world.validate_world`), pushes the old one on the undo
stack and bumps the revision. A refused edit leaves everything as it was.
Listeners run after the lock is released, so they may read the state again.
"""

from __future__ import annotations

import dataclasses
import threading
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from cdviz.app.problems import edit_refusal
from cdviz.errors import WorldError
from cdviz.world import PlannerSettings, World, check_world, validate_world

UNDO_DEPTH = 200
"""Most edits kept for undo."""


@dataclass(frozen=True)
class Snapshot:
    """The world and settings at one revision."""

    world: World
    """The world as it is at ``revision`` (its ``planner`` block holds the settings)."""
    revision: int
    """Counts accepted changes (edits, undos, imports, settings)."""

    @property
    def settings(self) -> PlannerSettings:
        return self.world.planner


@dataclass(frozen=True)
class EditOutcome:
    """What became of an edit."""

    accepted: bool
    """Whether the world changed."""
    revision: int
    """The revision after the edit (unchanged when refused)."""
    message: str = ""
    """Why it was refused (the WorldError message), empty when accepted."""


Listener = Callable[[Snapshot, str, "int | None"], None]
"""Called after every accepted change with the new snapshot, the edit's label and the
id of the client that made it (None: the server itself)."""


class EditorState:
    """The current world, an edit revision counter and the undo stack, behind one lock."""

    def __init__(self, world: World) -> None:
        check_world(world, world.name)
        self._lock = threading.RLock()
        self._world = world
        self._revision = 0
        self._undo: list[tuple[World, str]] = []
        """Worlds before each undoable edit, with that edit's label."""
        self._listeners: list[Listener] = []

    # ------------------------------------------------------------------ reading

    def snapshot(self) -> Snapshot:
        with self._lock:
            return Snapshot(self._world, self._revision)

    @property
    def world(self) -> World:
        with self._lock:
            return self._world

    @property
    def revision(self) -> int:
        with self._lock:
            return self._revision

    @property
    def can_undo(self) -> bool:
        with self._lock:
            return bool(self._undo)

    def on_change(self, listener: Listener) -> Listener:
        self._listeners.append(listener)
        return listener

    # ------------------------------------------------------------------ writing

    def apply(
        self,
        edit: Callable[[World], World],
        label: str = "edit",
        *,
        undoable: bool = True,
        origin: int | None = None,
    ) -> EditOutcome:
        """Apply ``edit`` (old world -> new world) if the result is a valid world.

        The edit runs under the lock, so concurrent edits are serialized and each
        sees the world its predecessor left.
        """
        with self._lock:
            old = new = self._world
            try:
                new = edit(old)
                # The full v1 validation (weights > 0, unique ids, simple polygons, ...),
                # not only check_world's geometry: an exported world must always load.
                validate_world(new, label)
            except WorldError as error:
                return EditOutcome(False, self._revision, edit_refusal(error, new))
            except (KeyError, ValueError) as error:
                return EditOutcome(False, self._revision, f"{label}: {error}")
            if new == old:
                return EditOutcome(True, self._revision)
            if undoable:
                self._undo.append((old, label))
                del self._undo[:-UNDO_DEPTH]
            self._world = new
            self._revision += 1
            snap = Snapshot(new, self._revision)
        self._notify(snap, label, origin)
        return EditOutcome(True, snap.revision)

    def preview(self, edit: Callable[[World], World]) -> World | None:
        """The world ``edit`` would make, if :meth:`apply` would accept it (nothing changes)."""
        with self._lock:
            old = self._world
        try:
            new = edit(old)
            validate_world(new, "preview")
        except (WorldError, KeyError, ValueError):
            return None
        return new

    def replace(
        self, world: World, label: str = "import", origin: int | None = None
    ) -> EditOutcome:
        """Swap in a whole world (an import); undoable."""
        return self.apply(lambda _old: world, label, origin=origin)

    def set_settings(self, origin: int | None = None, **changes: Any) -> EditOutcome:
        """Change planner settings (not an undo step; it still bumps the revision)."""
        return self.apply(
            lambda w: dataclasses.replace(w, planner=dataclasses.replace(w.planner, **changes)),
            "settings " + ", ".join(f"{k}={v}" for k, v in changes.items()),
            undoable=False,
            origin=origin,
        )

    def undo(self, origin: int | None = None) -> EditOutcome:
        """Go back to the world before the last accepted edit."""
        with self._lock:
            if not self._undo:
                return EditOutcome(False, self._revision, "nothing to undo")
            # Settings are not undo steps: keep the current ones.
            world, undone = self._undo.pop()
            self._world = dataclasses.replace(world, planner=self._world.planner)
            self._revision += 1
            snap = Snapshot(self._world, self._revision)
        self._notify(snap, f"undo {undone}", origin)
        return EditOutcome(True, snap.revision)

    def _notify(self, snap: Snapshot, label: str, origin: int | None) -> None:
        for listener in list(self._listeners):
            listener(snap, label, origin)


__all__ = ["EditOutcome", "EditorState", "Snapshot"]
