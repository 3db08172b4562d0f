"""The geometry of a spinning LiDAR's beams, shared by the sensor (sim.lidar) and a scan's reader.

Pure numpy (no MuJoCo): an agent process rebuilds the world points of a scan the world published
(sim.distributed.scan_feed) with the same arithmetic as the sensor that cast it, so equal ranges give
bit-equal points.

API: ``beam_directions(elevation_deg, azimuth_deg) -> (channels, columns, 3)`` unit vectors in the
sensor frame (x forward, z up); ``world_points(origin, rotation, directions_sensor, ranges) -> (M, 3)``.
"""

from __future__ import annotations

import numpy as np


def beam_directions(elevation_deg: np.ndarray, azimuth_deg: np.ndarray) -> np.ndarray:
    """(channels, columns, 3) unit beams: ``elevation_deg`` (channels,) by ``azimuth_deg`` (columns,)."""
    el = np.deg2rad(np.asarray(elevation_deg, dtype=np.float64))[:, None]
    az = np.deg2rad(np.asarray(azimuth_deg, dtype=np.float64))[None, :]
    return np.stack(
        np.broadcast_arrays(np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)), axis=-1
    )


def world_points(
    origin: np.ndarray, rotation: np.ndarray, directions_sensor: np.ndarray, ranges: np.ndarray
) -> np.ndarray:
    """(M, 3) world points (metres) of the beams that returned (finite ``ranges``, shape (channels, columns)).

    ``origin`` (3,) the sensor's world position, ``rotation`` (3, 3) world-from-sensor: the arithmetic
    of sim.lidar.Lidar.scan (``origin + (d_sensor @ R.T) * range``).
    """
    dirs_w = directions_sensor.reshape(-1, 3) @ np.asarray(rotation, dtype=np.float64).T
    dist = np.asarray(ranges, dtype=np.float64).reshape(-1)
    hit = np.isfinite(dist)
    return (np.asarray(origin, dtype=np.float64) + dirs_w * dist[:, None])[hit]
