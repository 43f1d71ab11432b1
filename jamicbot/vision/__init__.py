"""Perception, image side: quadrant canvas, window tracking, mark detection, overlays.

Pure numpy/OpenCV: no device, clock or file I/O. Image coordinates everywhere: u to the
right (column), v down (row), in pixels, with pixel centres at integer coordinates.
"""

from jamicbot.vision.quadrant import Canvas, QuadLayout, Region
from jamicbot.vision.tracker import Track, WindowTracker

__all__ = ["Canvas", "QuadLayout", "Region", "Track", "WindowTracker"]
