"""Road geometry, presets, lane-camera / IMU sensor models and road plots.

Only :mod:`lpvlane.conventions` and :mod:`lpvlane.errors` are imported from the rest of lpvlane.
"""

from lpvlane.road.camera import CameraSettings, Imu, ImuSettings, LaneCamera, LaneMeasurement
from lpvlane.road.figures import plot_road
from lpvlane.road.geometry import Arc, Clothoid, Projection, Road, Segment, Straight, make_road
from lpvlane.road.presets import ROAD_NAMES, get_road, highway, highway_family, interchange

__all__ = [
    "Arc", "Clothoid", "Projection", "Road", "Segment", "Straight", "make_road",
    "ROAD_NAMES", "get_road", "highway", "highway_family", "interchange",
    "CameraSettings", "Imu", "ImuSettings", "LaneCamera", "LaneMeasurement",
    "plot_road",
]
