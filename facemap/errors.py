"""facemap's errors: each names the problem in words a user can act on.

``FacemapError`` and its subclasses mean "this input cannot be used": the
command line prints their message on one line and exits 1.  Anything else
that escapes a command is a bug in facemap (an *internal error*), reported
as such with its traceback in a file.  ``Interrupted`` is raised by the
command line's SIGTERM and SIGHUP handlers so that those signals unwind the
work as Ctrl-C does (temporary files removed, workers stopped).
"""


class FacemapError(Exception):
    """Base class; the CLI prints the message and exits non-zero."""


class NoFaceFound(FacemapError):
    """The photo has no detectable frontal face."""


class FeatureError(FacemapError):
    """Eyes, brows or mouth were found where a face cannot have them."""


class ImageError(FacemapError):
    """The file is missing, not an image, corrupt, or of an unusable size or type."""


class FaceIndexError(NoFaceFound):
    """The photo has faces, but fewer than the face index asked for (``--face N``)."""


class UsageError(FacemapError):
    """Options that do not go together or a value out of range, found after parsing (exit 2)."""


class Interrupted(KeyboardInterrupt):
    """A signal (SIGTERM, SIGHUP) asked the command to stop; it unwinds as Ctrl-C does.

    Parameters
    ----------
    signum : int
        The signal's number; the command line exits with ``128 + signum``.
    """

    def __init__(self, signum: int) -> None:
        super().__init__(signum)
        self.signum = int(signum)


from render.errors import RenderError  # noqa: E402 - the renderer's base error, mapped below

#: The errors that mean "this input cannot be used" (reported in words, exit 1): facemap's own
#: and the renderer's (``render`` imports nothing from facemap, so it has a base error of its own).
REPORTED: tuple[type[Exception], ...] = (FacemapError, RenderError)
