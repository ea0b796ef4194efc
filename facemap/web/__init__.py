"""The talking face in a web browser: a WebGL2 player, its data, ``export-web`` and the kiosk's page.

The player (``index.html`` + ``player.js``, package data beside this file) draws
the same three layers as ``render.renderer`` (mouth interior, photo layers,
edge strips) with the same ``shaders/`` programs in their GLSL ES 3.00 form
(:mod:`facemap.web.shaders_es`), and poses the face itself from a control
track with the rig's own fields (:mod:`facemap.web.bundle`), so what it
shows is the Python renderer's frame, from a few hundred kilobytes.
"""

from .bundle import FaceBundle, audio_payload, face_bundle, track_payload
from .shaders_es import PROGRAMS, es_sources

__all__ = ["FaceBundle", "face_bundle", "track_payload", "audio_payload", "es_sources", "PROGRAMS"]
