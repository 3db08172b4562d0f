"""One neighbour tau (issue 10): the training env, mps eval, the runner and mps validate read the same values.

Each reader is run on the same ground: the env (and so ``mps eval``, whose observations are the env's)
reads the layout's per-cell tau map; the runner (sim.mission_policy) and ``mps validate``
(sim.validation) read the UGV's sensed map, here a perfect one (every cell's DEM height), so the
sensed values must equal the env's exactly where the sensed map covers the neighbour's 3x3 window.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from mission.features import neighbour_slopes_deg
from mission.fuzzy import FuzzyModel
from mission.grid import Grid
from mission.localmap import LocalElevationMap
from mission.traversability import roughness_map_m
from policies.env import TerrainNavEnv
from policies.policy import load_policy
from policies.validation_grid import Episode, draw_episodes, episode_seeds, nav_config
from sim.mission_state import MissionConfig
from sim.mission_task import MissionTask
from sim.validation import ValidationConfig
from sim.validation_drive import _Drive, _sensed_tau8

TILES = (
    "pypi_lidar/dem.tif",
    "opentopography_RGR-pdal-topo/demsd2011.tif",
    "lsdtopotools_ExampleTopoDatasets/gabilan.bil",
    "cran_spatial.tools/tahoe_lidar_bareearth.tif",
)


def _perfect_map(drive: _Drive) -> LocalElevationMap:
    """A local map of the whole physics tile holding every cell's true height (perfect sensing)."""
    t = drive.terrain
    rows, cols = t.shape
    c = t.cell_size
    lm = LocalElevationMap((rows, cols), c, ((cols // 2 + 0.5) * c, (rows // 2 + 0.5) * c))
    assert lm.origin_cell == (0, 0)
    yy, xx = np.mgrid[0:rows, 0:cols]
    lm.add_points(np.stack([(xx.ravel() + 0.5) * c, (yy.ravel() + 0.5) * c, t.height.ravel()], axis=1))
    return lm


def _readers_agree(episode: Episode, cells: int = 12) -> None:
    """Walk the episode's env a few random moves; at every interior cell all four readers agree."""
    n = episode.layout.tau.shape[0]
    env = TerrainNavEnv(nav_config(episode.source, n, obstacle_fraction=0.0, path_planner="astar"))
    opts = {
        "height": episode.layout.height,
        "tau": episode.layout.tau,
        "blocked": episode.layout.blocked,
        "start": episode.layout.start,
        "goal": episode.layout.goal,
    }
    obs, _ = env.reset(seed=episode.seed, options=opts)
    cfg = ValidationConfig(size=n, episodes=1)
    drive = _Drive(episode, cfg, np.random.default_rng(0), (0.0, 0.0))
    drive.sensor.map = _perfect_map(drive)
    pad = drive.pad
    task = MissionTask.__new__(MissionTask)  # the runner's reader needs only its sensors, grid and config
    task.sensors = {"ugv1": drive.sensor}
    task.grid = Grid.from_blocked(np.zeros(drive.terrain.shape, dtype=bool), drive.terrain.cell_size)
    task.cfg = MissionConfig()
    rng = np.random.default_rng(episode.seed)
    checked = 0
    for _ in range(60):
        r, c = env.cell
        # Off-crop neighbours are -1 on the crop's grid only; and a generated crop (no tile around it)
        # has its border cells' tau from fewer neighbours, while physics pads it by repeating edges.
        if 2 <= r < n - 2 and 2 <= c < n - 2:
            env8 = env.neighbour_tau()
            np.testing.assert_array_equal(obs[-8:], env8.astype(np.float32))  # mps eval's observation
            validate8, _ = _sensed_tau8(drive, env, (r, c))
            runner8 = task._tau8("ugv1", (r + pad, c + pad))
            np.testing.assert_allclose(validate8, env8, atol=1e-9)
            np.testing.assert_allclose(runner8, env8, atol=1e-9)
            checked += 1
            if checked >= cells:
                break
        obs, *_ = env.step(int(rng.integers(4)))
    assert checked >= 3


@pytest.mark.parametrize("tile", TILES)
def test_readers_agree_on_real_tiles(dem_dir, tile):
    path = dem_dir / tile
    if not path.is_file():
        pytest.skip(f"{path} is absent")
    for ep in draw_episodes(str(path), size=16, seeds=episode_seeds(3, 2), path_planner="astar"):
        _readers_agree(ep)


def _plane(n: int, deg: float, aspect_deg: float) -> np.ndarray:
    yy, xx = np.mgrid[0:n, 0:n].astype(float)
    a = math.radians(aspect_deg)
    return math.tan(math.radians(deg)) * (xx * math.cos(a) + yy * math.sin(a))


def test_readers_agree_on_a_20_degree_plane_where_the_thesis_reading_differs():
    n = 14
    h = _plane(n, 20.0, 45.0)
    env = TerrainNavEnv(nav_config("flat", n, obstacle_fraction=0.0, path_planner="astar"))
    env.reset(seed=1, options={"height": h, "start": (3, 3), "goal": (10, 10)})
    _readers_agree(Episode("flat", 0, 1, env.layout))
    # The thesis's reading (eq. 3.2 from the robot's cell towards each neighbour) is another number:
    # 0.017 off here (1 m cells), 0.16 on the same plane with 0.5 m cells (the figure of issue 10).
    assert _thesis_gap(h, 1.0, (6, 6)) > 0.01
    assert _thesis_gap(_plane(n, 20.0, 20.0) * 0.5, 0.5, (6, 6)) > 0.15


def _thesis_gap(h: np.ndarray, cell: float, rc: tuple[int, int]) -> float:
    """Largest |thesis reading - per-cell reading| over the 8 neighbours of ``rc``."""
    from mission.grid import NEIGHBOURS
    from mission.traversability import neighbour_tau, tau_maps

    model = FuzzyModel()
    r, c = rc
    rough = roughness_map_m(h)
    nb_rough = np.array([rough[r + dr, c + dc] for dr, dc in NEIGHBOURS])
    thesis = model.tau(neighbour_slopes_deg(h, cell, r, c), nb_rough)
    return float(np.max(np.abs(thesis - neighbour_tau(tau_maps(h, cell, model).tau, r, c))))


def test_a_policy_reads_the_same_observation_in_the_env_and_in_validate():
    """The shipped A2C acts the same on the env's observation and on validate's (perfectly) sensed one."""
    pol = load_policy("a2c")
    ep = draw_episodes("builtin", size=12, seeds=episode_seeds(2, 1), path_planner="astar")[0]
    env = TerrainNavEnv(nav_config("builtin", 12, obstacle_fraction=0.0, path_planner="astar"))
    obs, _ = env.reset(seed=ep.seed)
    drive = _Drive(ep, ValidationConfig(size=12, episodes=1), np.random.default_rng(0), (0.0, 0.0))
    drive.sensor.map = _perfect_map(drive)
    from policies.env import thesis_observation

    sensed, _ = _sensed_tau8(drive, env, env.cell)
    assert pol.act(obs) == pol.act(thesis_observation(env.subgoal_angle(), sensed))
