"""Frame sources for the mission runtime: video files, image folders and camera devices.

The sources themselves are :mod:`perception.sources` (``diverid extract``
reads frames too, and perception never imports drivers); this module is the
drivers' name for them, which mission configs and tests use::

    camera: {type: video, path: dive3.mp4, underwater: true}
    camera: {type: folder, path: frames/, fps: 15}
    camera: {type: camera, device: 0, width: 1280, height: 720}
"""

from perception.sources import (IMAGE_EXTENSIONS, MAX_CONSECUTIVE_FAILURES, SOURCE_TYPES, VIDEO_EXTENSIONS,
                                CameraDeviceSource, FrameSource, ImageFolderSource, SourceStats, VideoFileSource,
                                as_bgr, open_source, parse_device)

__all__ = ["IMAGE_EXTENSIONS", "MAX_CONSECUTIVE_FAILURES", "SOURCE_TYPES", "VIDEO_EXTENSIONS", "CameraDeviceSource",
           "FrameSource", "ImageFolderSource", "SourceStats", "VideoFileSource", "as_bgr", "open_source",
           "parse_device"]
