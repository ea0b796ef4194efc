"""Frames -> MP4: a speech track rendered on the fixed-step clock (:mod:`.frames`) and encoded with its
sound through ffmpeg (:mod:`.export`)."""

from __future__ import annotations

from .frames import RenderTimes, VideoSettings, output_size, render_video

__all__ = ["RenderTimes", "VideoSettings", "output_size", "render_video"]
