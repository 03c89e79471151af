"""The local web app (``hrcr app``): Dash + Plotly 3D; needs the ``app`` extra.

>>> from hrcr.app import create_app, run   # doctest: +SKIP
>>> run(port=8050)                         # doctest: +SKIP
"""

from __future__ import annotations

__all__ = ["create_app", "run"]


def create_app():
    """The Dash app (see :func:`hrcr.app.server.create_app`)."""
    from .server import create_app as _create

    return _create()


def run(host: str = "127.0.0.1", port: int = 8050, *, debug: bool = False) -> None:
    """Serve the app on ``host:port`` (see :func:`hrcr.app.server.run`)."""
    from .server import run as _run

    _run(host=host, port=port, debug=debug)
