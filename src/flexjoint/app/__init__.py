"""``flexjoint app``: the interactive design bench in the browser (docs/app.md).

Drag a gain and watch the step response, the cost and the stability verdict change;
tune in the background; export the gains. Needs the optional extra ``flexjoint[app]``
(Dash); this package imports without it, and :func:`create_app` / :func:`serve` say what to
install when it is missing.

* :mod:`flexjoint.app.bench` — the controls, validation and one redraw (no web framework);
* :mod:`flexjoint.app.tune` — the ``Tune`` button's background ``flexjoint tune``;
* :mod:`flexjoint.app.web` — the Dash layout and callbacks;
* :mod:`flexjoint.app.server` — serving it, ``flexjoint app``.

Examples
--------
>>> from flexjoint.app import create_app, serve   # doctest: +SKIP
>>> serve(create_app(controller="pd-pd"), port=8050)   # doctest: +SKIP
"""

from __future__ import annotations

from typing import Any

from .server import DEFAULT_PORT, AppServer, serve

__all__ = ["DEFAULT_PORT", "AppServer", "create_app", "serve"]


def create_app(**kwargs: Any) -> Any:
    """The bench's Dash application (:func:`flexjoint.app.web.create_app`; needs ``flexjoint[app]``)."""
    from .server import _require_dash

    _require_dash()
    from .web import create_app as _create

    return _create(**kwargs)
