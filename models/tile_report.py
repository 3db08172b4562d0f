"""The tile report of ``mps terrain``: size, elevation range and slope statistics of a Terrain."""

from __future__ import annotations

import numpy as np

from models.slope import gradient_slope_deg
from models.terrain import Terrain


def tile_report(terrain: Terrain) -> dict:
    """Summarise the tile: size, elevation range, slope statistics (JSON-ready; metres, degrees)."""
    rows, cols = terrain.shape
    width, depth = terrain.extent_m
    s = gradient_slope_deg(terrain.height, terrain.cell_size)
    h = terrain.height
    low, high = float(h.min()), float(h.max())
    meta = terrain.meta
    native = {
        k: meta[k]
        for k in (
            "format",
            "crs",
            "native_shape",
            "native_cell_m",
            "native_cell_deg",
            "center_lat_deg",
            "center_lonlat_deg",
            "nodata",
            "holes_filled",
            "largest_hole_cells",
            "trimmed_margins",
            "native_row0",
        )
        if k in meta
    }
    return {
        "name": terrain.name,
        "source": meta.get("source", terrain.name),
        "cells": [rows, cols],
        "cell_size_m": terrain.cell_size,
        "extent_m": [width, depth],
        "elevation_m": {
            "min": terrain.datum_m + low,
            "max": terrain.datum_m + high,
            "mean": terrain.datum_m + float(h.mean()),
            "relief": high - low,
            "datum": terrain.datum_m,
        },
        "slope_deg": {
            "mean": float(s.mean()),
            "p50": float(np.percentile(s, 50)),
            "p95": float(np.percentile(s, 95)),
            "max": float(s.max()),
        },
        "native": native,
    }
