"""The guard of every widget callback: an error becomes a notification, never an exception in
Panel (which would only reach the server log) and never the end of the session."""

from __future__ import annotations

import functools
import logging

log = logging.getLogger(__name__)

__all__ = ["guarded"]


def guarded(state, what: str = ""):
    """Decorator: run a widget callback, turning any error into a notification of ``state`` (never
    raised).  Bad input (``InputError``, ``ValueError``, ``KeyError``, ``OSError``) is one line;
    anything else is logged and shown as an internal error.  ``state.notify`` strips server paths."""

    def deco(fn):
        @functools.wraps(fn)
        def wrapper(*args, **kwargs):
            try:
                return fn(*args, **kwargs)
            except (ValueError, KeyError, OSError) as exc:
                state.notify("error", f"{what}{': ' if what else ''}{state.describe_error(exc)}")
            except Exception as exc:  # a bug: log it, tell the user, keep the session
                log.exception("callback %s failed", fn.__name__)
                state.notify("error", f"{what}{': ' if what else ''}internal error {type(exc).__name__}: {exc}")
            return None

        return wrapper

    return deco
