"""Camera frames at the edge: a folder of images or an OpenCV video device, opened by URL.

``open_source("FRAMES/")`` yields :class:`Frame` objects; ``open_source("/dev/video0")`` or
``open_source("0")`` reads from a capture device.  Unreadable frames are skipped with a warning
naming them; :func:`load_frames` raises :class:`CaptureError` when too few usable frames remain.
"""

from drivers.camera.folder import IMAGE_EXTENSIONS, exif_focal_mm, folder_frames
from drivers.camera.frame import Frame
from drivers.camera.source import load_frames, open_source
from drivers.camera.video import video_frames

__all__ = ["Frame", "IMAGE_EXTENSIONS", "exif_focal_mm", "folder_frames", "load_frames", "open_source", "video_frames"]
