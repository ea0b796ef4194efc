"""facemap's errors: each names the problem in words a user can act on."""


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
