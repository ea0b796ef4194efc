"""facemap's optional parts (pip extras) and the one-line error a missing one gives.

``pip install facemap`` fits, renders (headless: EGL or OSMesa) and speaks
(espeak-ng) offline; these need an extra:

=================  ===================================  =====================================
extra              packages                             for
=================  ===================================  =====================================
``recognition``    pocketsphinx                         phonemes from recorded speech
``live``           glfw, sounddevice                    windows (play, kiosk, editor), sound
``cluster``        distributed                          ``facemap batch --scheduler``
``web``            starlette, uvicorn                   the kiosk's HTTP server
=================  ===================================  =====================================
"""

from __future__ import annotations

import importlib
from types import ModuleType

from .errors import FacemapError

__all__ = ["MissingExtra", "EXTRAS", "require", "missing_extra"]

#: Top-level module -> (extra that installs it, what needs it).
EXTRAS: dict[str, tuple[str, str]] = {
    "pocketsphinx": ("recognition", "speech recognition"),
    "glfw": ("live", "a window"),
    "sounddevice": ("live", "sound output"),
    "distributed": ("cluster", "--scheduler (Dask)"),
    "starlette": ("web", "the kiosk's HTTP server"),
    "uvicorn": ("web", "the kiosk's HTTP server"),
}


class MissingExtra(FacemapError):
    """An optional part of facemap is not installed; the message names the extra that installs it."""

    def __init__(self, extra: str, what: str) -> None:
        super().__init__(f"{what} needs the '{extra}' extra: pip install 'facemap[{extra}]'")
        self.extra = extra


def missing_extra(exc: ModuleNotFoundError) -> MissingExtra | None:
    """The ``MissingExtra`` that a failed import of an optional package means, or None for any other module.

    Parameters
    ----------
    exc : ModuleNotFoundError
        The error of the import.

    Examples
    --------
    >>> print(missing_extra(ModuleNotFoundError(name="pocketsphinx")))
    speech recognition needs the 'recognition' extra: pip install 'facemap[recognition]'
    """
    top = (exc.name or "").split(".")[0]
    if top not in EXTRAS:
        return None
    return MissingExtra(*EXTRAS[top])


def require(module: str, what: str | None = None) -> ModuleType:
    """Import ``module`` (one of ``EXTRAS``), or raise ``MissingExtra`` naming its extra.

    Parameters
    ----------
    module : str
        The module to import, such as ``"pocketsphinx"``.
    what : str, optional
        What needs it, for the message (``EXTRAS``' words by default).

    Returns
    -------
    module
    """
    top = module.split(".")[0]
    if top not in EXTRAS:
        raise ValueError(f"require() takes one of the optional modules {sorted(EXTRAS)}, got {module!r}")
    try:
        return importlib.import_module(module)
    except ModuleNotFoundError as e:
        if (e.name or "").split(".")[0] != top:
            raise
        extra, words = EXTRAS[top]
        raise MissingExtra(extra, what or words) from None
