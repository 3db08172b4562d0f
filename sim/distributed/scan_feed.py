"""LiDAR scans over the wire: the world publishes a robot's scan, its agent rebuilds the points.

World side: :func:`scan_message` turns a sim.lidar.Scan into a ``LidarScan`` (schema v2,
mission.distributed.messages): the sensor's pose and the (channels, columns) ranges as float32
bytes. At the default ``light`` LiDAR (16 x 360 beams) that is 23,040 bytes of ranges and about
23.3 kB per message, 10 times a second: 1.86 Mbit/s per robot on its onboard link (the robot's keys
bypass the radio's network model, docs/distributed.md).

Agent side: :class:`ScanReader` rebuilds the world points of a received scan with the sensor's own
beam geometry (sim.lidar_beams), so a scan gives the agent the points the sensor cast, up to the
float32 rounding of the ranges (under 2 micrometres at 30 m). sim.sensed_map.SensedMap.add_scan then
builds the local map exactly as sim.sensing.TerrainSensor.update does in process.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from mission.distributed.messages import LidarScan
from sim.lidar_beams import beam_directions, world_points


def scan_message(scan: Any, t: float, sender: str = "world") -> LidarScan:
    """The ``LidarScan`` of a sim.lidar.Scan taken at sim time ``t`` (s)."""
    az = np.asarray(scan.azimuth_deg, dtype=np.float64)
    step = float(az[1] - az[0]) if az.size > 1 else 360.0
    return LidarScan(
        t=round(float(t), 6),
        sender=sender,
        robot=scan.robot,
        origin=(float(scan.origin[0]), float(scan.origin[1]), float(scan.origin[2])),
        rotation=tuple(float(v) for v in np.asarray(scan.rotation, dtype=np.float64).reshape(9)),
        elevation_deg=tuple(float(v) for v in scan.elevation_deg),
        azimuth_min_deg=float(az[0]) if az.size else 0.0,
        azimuth_step_deg=step,
        ranges=np.ascontiguousarray(scan.ranges, dtype="<f4").tobytes(),
    )


class ScanReader:
    """The agent's reader of its robot's scans: :meth:`points` of each ``LidarScan`` (beams cached)."""

    def __init__(self) -> None:
        self._beams: dict[tuple, np.ndarray] = {}

    def directions(self, msg: LidarScan) -> np.ndarray:
        """(channels, columns, 3) sensor-frame beam directions of ``msg``'s LiDAR."""
        channels = len(msg.elevation_deg)
        columns = len(msg.ranges) // 4 // max(1, channels)
        key = (msg.elevation_deg, msg.azimuth_min_deg, msg.azimuth_step_deg, columns)
        if key not in self._beams:
            az = msg.azimuth_min_deg + np.arange(columns) * msg.azimuth_step_deg
            self._beams[key] = beam_directions(np.asarray(msg.elevation_deg), az)
        return self._beams[key]

    def points(self, msg: LidarScan) -> tuple[np.ndarray, np.ndarray]:
        """(origin (3,), hits (M, 3)) in world metres of one scan."""
        dirs = self.directions(msg)
        ranges = np.frombuffer(msg.ranges, dtype="<f4").astype(np.float64).reshape(dirs.shape[:2])
        origin = np.asarray(msg.origin, dtype=np.float64)
        rot = np.asarray(msg.rotation, dtype=np.float64).reshape(3, 3)
        return origin, world_points(origin, rot, dirs, ranges)
