"""The renderer's errors: all are :class:`RenderError` (``facemap.errors.REPORTED`` lets the CLI report them)."""

from __future__ import annotations

__all__ = ["RenderError", "GLBackendError", "ShaderError"]


class RenderError(Exception):
    """Rendering cannot go ahead (bad input, missing asset, unusable size)."""


class GLBackendError(RenderError):
    """No OpenGL context of the requested kind; the message says what to install."""


class ShaderError(RenderError):
    """A shader failed to compile or link; the message names the file and shows its numbered source."""
