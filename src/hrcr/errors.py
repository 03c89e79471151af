"""User-facing errors: values shown as the user wrote them, fields renamed per source.

Every mistake a user can make ends in a ``ValueError`` whose message names the file, the
key as written there, the value and what is allowed; the CLI prints it as one
``hrcr: error: …`` line (:func:`hrcr.cli.main`). This module holds the two helpers that
make such messages: :func:`show` (a value without numpy's ``np.float64(…)`` reprs) and
:class:`FieldError` (a validation error that a file reader can re-word with the file's
key names).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

__all__ = ["FieldError", "show"]


def _plain(v: Any) -> Any:
    if isinstance(v, np.generic):
        return v.item()
    if isinstance(v, np.ndarray):
        return v.tolist()
    if isinstance(v, tuple | list):
        return [_plain(x) for x in v]
    if isinstance(v, dict):
        return {k: _plain(x) for k, x in v.items()}
    return v


def show(value: Any, limit: int = 80) -> str:
    """``repr`` of a value with numpy scalars and arrays as plain Python, shortened.

    >>> show(np.float64(0.5)), show((1, np.int64(2))), show("a")
    ('0.5', '[1, 2]', "'a'")
    """
    text = repr(_plain(value))
    return text if len(text) <= limit else text[: limit - 3] + "..."


class FieldError(ValueError):
    """A field of a parameter object is invalid.

    ``template`` names fields as ``{field}``; ``str()`` renders them as ``Owner.field``,
    :meth:`render` with the names of another source (a file's keys).
    """

    def __init__(self, owner: str, template: str, fields: tuple[str, ...]) -> None:
        self.owner = owner
        self.template = template
        self.fields = fields
        super().__init__(self.render({f: f"{owner}.{f}" for f in fields}))

    def render(self, names: Mapping[str, str]) -> str:
        """The message with each ``{field}`` written as ``names[field]``."""
        return self.template.format(**{f: names.get(f, f) for f in self.fields})
