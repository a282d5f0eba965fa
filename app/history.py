"""Undo and redo of a session's design changes (``docs/app.md``, "Undo and redo").

A design is what the user tunes: the project's ``lq`` block (Q, R, the design instant), its
``filters`` list and the session's gain-table edits.  :class:`DesignHistory` keeps the designs
before each change (``undo``) and the designs undone (``redo``).  A slider sends tens of values a
second while it moves: changes of the same kind (the same slider, the same filter parameter) that
follow each other within ``coalesce_s`` are one step, so one undo returns to where the drag began.
Nothing here knows the state; :class:`~app.state.ProjectState` records and applies the designs.
"""

from __future__ import annotations

import copy
import time
from dataclasses import dataclass
from typing import Callable

__all__ = ["Design", "DesignHistory", "COALESCE_S", "MAX_STEPS"]

#: Changes of one kind closer than this [s] are one undo step (a slider drag).
COALESCE_S = 0.8
#: Undo steps kept per session.
MAX_STEPS = 100


@dataclass(frozen=True)
class Design:
    """The design part of a project: ``lq`` (dict), ``filters`` (list, or None when the project
    has no ``filters`` key) and the gain-table ``gain_edits`` (tuple)."""

    lq: dict
    filters: list | None
    gain_edits: tuple

    @classmethod
    def of(cls, project_data: dict, gain_edits: tuple) -> "Design":
        filters = project_data.get("filters")
        return cls(copy.deepcopy(project_data["lq"]), copy.deepcopy(filters) if filters is not None else None,
                   tuple(gain_edits))

    def data_with(self, project_data: dict) -> dict:
        """``project_data`` (not modified) with this design's ``lq`` and ``filters``."""
        data = {**project_data, "lq": copy.deepcopy(self.lq)}
        if self.filters is None:
            data.pop("filters", None)
        else:
            data["filters"] = copy.deepcopy(self.filters)
        return data


class DesignHistory:
    """Undo and redo stacks of :class:`Design`.

    ``record(before, kind)`` is called before a change with the design it replaces; a change of the
    same ``kind`` as the previous one within ``coalesce_s`` extends that step.  A recorded change
    clears the redo stack.  ``undo(current)`` / ``redo(current)`` return the design to apply (None
    when there is none) and push ``current`` on the other stack.
    """

    def __init__(self, coalesce_s: float = COALESCE_S, max_steps: int = MAX_STEPS,
                 clock: Callable[[], float] = time.monotonic):
        self.coalesce_s = coalesce_s
        self.max_steps = max_steps
        self._clock = clock
        self._undo: list[Design] = []
        self._redo: list[Design] = []
        self._last: tuple[str, float] | None = None

    @property
    def can_undo(self) -> bool:
        return bool(self._undo)

    @property
    def can_redo(self) -> bool:
        return bool(self._redo)

    def __len__(self) -> int:
        return len(self._undo)

    def record(self, before: Design, kind: str) -> None:
        now = self._clock()
        last = self._last
        self._last = (kind, now)
        self._redo.clear()
        if last is not None and last[0] == kind and now - last[1] < self.coalesce_s and self._undo:
            return  # the same slider still moving: one step
        self._undo.append(before)
        del self._undo[:-self.max_steps]

    def undo(self, current: Design) -> Design | None:
        return self._move(self._undo, self._redo, current)

    def redo(self, current: Design) -> Design | None:
        return self._move(self._redo, self._undo, current)

    def _move(self, src: list, dst: list, current: Design) -> Design | None:
        self._last = None  # the next change is a step of its own
        if not src:
            return None
        dst.append(current)
        return src.pop()

    def clear(self) -> None:
        self._undo.clear()
        self._redo.clear()
        self._last = None
