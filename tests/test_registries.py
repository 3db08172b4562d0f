"""Every registry fails loudly on an unknown name, and every registered name works (models.registry).

Parametrised over the registries themselves, so a name added to one is tested without editing this file.
"""

from __future__ import annotations

import numpy as np
import pytest
from run_scenarios import scenario_text

from mission.comm import TOPOLOGIES, make_comm_graph
from mission.names import (
    CONTROLLERS,
    PATH_ESTIMATORS,
    UGV_ESTIMATORS,
    learned_controllers,
    route_controllers,
    scenario_controllers,
    sensing_controllers,
)
from mission.sampling import ESTIMATORS
from models.errors import InputError, MpsError, PlanningError, ScenarioError
from models.registry import Registry
from models.sources import DEM_SOURCES, tile_sources
from policies.env import OBSERVATIONS, NavConfig, TerrainNavEnv
from policies.policy import POLICIES, load_policy
from policies.registry import ENV_IDS
from policies.tiles import TILE_SOURCES, resolve_sources
from policies.validation_grid import check_controller

REGISTRIES = {
    "controller": CONTROLLERS,
    "UGV estimator": UGV_ESTIMATORS,
    "estimator": ESTIMATORS,
    "DEM source": DEM_SOURCES,
    "topology": TOPOLOGIES,
    "policy": POLICIES,
    "observation variant": OBSERVATIONS,
    "env id": ENV_IDS,
}

SCENARIO = scenario_text("registries_template")


def scenario(source="flat", estimator="dijkstra", controller="astar") -> str:
    return SCENARIO.format(source=source, estimator=estimator, controller=controller)


@pytest.mark.parametrize("kind", sorted(REGISTRIES))
def test_unknown_name_is_one_line_naming_kind_name_and_known_names(kind):
    reg = REGISTRIES[kind]
    assert reg.kind == kind and len(reg) > 0
    with pytest.raises(MpsError) as exc:
        reg.get("no-such-name")
    msg = str(exc.value)
    assert "\n" not in msg and f"unknown {kind} 'no-such-name'" in msg
    for name in reg:
        assert repr(name) in msg
    assert isinstance(exc.value, reg.error_type)


def test_registry_refuses_a_second_entry_of_one_name_and_keeps_order():
    reg: Registry[int] = Registry("thing", {"b": 1, "a": 2})
    assert reg.names() == ("b", "a") and reg["a"] == 2 and "c" not in reg and 3 not in reg
    reg.add("c")(3)
    assert reg.names(lambda v: v > 1) == ("a", "c")
    with pytest.raises(ValueError, match="registered already"):
        reg.register("a", 4)
    with pytest.raises(InputError, match=r"unknown thing \['x'\]"):
        reg.get(["x"])  # an unhashable name is an unknown name too


# --- controllers: the mission's names against the policies' implementations -------------------------


def test_controller_order_is_the_validate_seeding_order():
    assert CONTROLLERS.names() == ("astar", "a2c", "dqn", "q", "ga", "greedy", "random")
    assert scenario_controllers() == ("astar", "a2c", "dqn", "q", "ga")
    assert route_controllers() == {"astar", "ga"}
    assert set(learned_controllers()) == {"q", "dqn", "a2c"}
    assert sensing_controllers() == ("a2c", "dqn", "q", "ga")  # refused with --no-lidar (sim.episode)


def test_every_policy_is_a_policy_controller_and_back():
    assert set(POLICIES) == set(CONTROLLERS.names(lambda c: c.policy))


@pytest.mark.parametrize("name", CONTROLLERS.names())
def test_every_controller_is_accepted_and_builds(name):
    assert check_controller(name) == name
    spec = CONTROLLERS[name]
    if spec.policy and not spec.learned:
        assert load_policy(name).name == name  # the baselines need no weights
    if spec.scenario:
        from mission.scenario import parse_scenario

        assert parse_scenario(scenario(controller=name)).agents[0].controller == name


@pytest.mark.parametrize("name", ["greedy", "random", "ppo"])
def test_a_scenario_refuses_a_controller_it_cannot_run(name):
    from mission.scenario import parse_scenario

    with pytest.raises(ScenarioError) as exc:
        parse_scenario(scenario(controller=name), path="s.toml")
    msg = str(exc.value)
    assert "agents[0].controller" in msg and f"unknown controller {name!r}" in msg
    assert msg.endswith(f"expected one of {list(scenario_controllers())}")


# --- estimators ---------------------------------------------------------------------------------------


@pytest.mark.parametrize("name", UGV_ESTIMATORS.names())
def test_every_ugv_estimator_is_a_scenario_estimator_that_bids(name):
    from mission.bids import BidAgent, BidTask
    from mission.grid import Grid
    from mission.plan import UgvEstimator
    from mission.scenario import parse_scenario

    assert parse_scenario(scenario(estimator=name)).allocation.ugv_estimator == name
    est = UgvEstimator(Grid.from_blocked(np.zeros((12, 12), bool), 1.0), name, budget_s=0.2, seed=0)
    d = est(BidAgent(0, "u", "ugv", (1.5, 1.5), 1.0, 3), (1.5, 1.5), BidTask(0, "t", "any", (9.5, 1.5), 1.0))
    assert 8.0 - 1e-6 <= d < 9.0


def test_an_unknown_ugv_estimator_names_the_key():
    from mission.scenario import parse_scenario

    with pytest.raises(ScenarioError, match=r"allocation.ugv_estimator: unknown UGV estimator 'rrt'"):
        parse_scenario(scenario(estimator="rrt"), path="s.toml")


def test_path_estimator_names_are_the_implemented_ones():
    assert PATH_ESTIMATORS.names() == ESTIMATORS.names()
    assert PATH_ESTIMATORS.error_type is ESTIMATORS.error_type is PlanningError


@pytest.mark.parametrize("name", ESTIMATORS.names())
def test_every_path_estimator_finds_the_straight_path(name):
    from mission.grid import Grid
    from mission.sampling import SamplingConfig, estimate_path

    g = Grid.from_blocked(np.zeros((12, 12), bool), 1.0)
    cfg = SamplingConfig(direct=False)
    est = estimate_path(g, (1.5, 1.5), (9.5, 1.5), planner=name, budget_s=0.2, seed=0, config=cfg)
    assert est.solved and 8.0 - 1e-6 <= est.length_m < 8.0 * 1.15


# --- DEM sources ----------------------------------------------------------------------------------------


def test_every_dem_source_resolves_to_tiles():
    assert set(TILE_SOURCES) == set(DEM_SOURCES)
    assert tile_sources() == ("builtin", "flat", "procedural")


@pytest.mark.parametrize("name", DEM_SOURCES.names())
def test_every_dem_source_is_read_where_it_may_be(name, tmp_path):
    from mission.scenario import parse_scenario

    sources, procedural = resolve_sources(name)
    assert isinstance(sources, tuple) and isinstance(procedural, bool)
    if name in tile_sources():
        assert parse_scenario(scenario(source=name)).terrain.source == name
    else:
        with pytest.raises(ScenarioError, match=r"terrain\.source"):
            parse_scenario(scenario(source=name), path="s.toml")


def test_a_dem_file_is_the_other_kind_of_source(tmp_path):
    from mission.scenario import parse_scenario

    p = tmp_path / "dem.npy"
    np.save(p, np.zeros((12, 12)))
    assert resolve_sources(str(p)) == ((str(p),), False)
    assert parse_scenario(scenario(source=str(p))).terrain.source_path() == p
    assert parse_scenario(scenario(source="flat")).terrain.source_path() is None


# --- observation variants, env ids, topologies -------------------------------------------------------------


@pytest.mark.parametrize("variant", OBSERVATIONS.names())
def test_every_observation_variant_builds_an_env_whose_observation_fits_its_space(variant):
    env = TerrainNavEnv(config=NavConfig(size=8, variant=variant, source="flat", path_planner="astar"))
    obs, _ = env.reset(seed=0)
    assert env.observation_space.contains(obs) and np.all(np.isfinite(obs))


def test_every_env_id_names_a_variant():
    assert all(variant in OBSERVATIONS for _, variant in ENV_IDS.items())
    with pytest.raises(InputError, match="unknown observation variant 'rich'"):
        NavConfig(variant="rich")


@pytest.mark.parametrize("topology", TOPOLOGIES.names())
def test_every_topology_builds_a_connected_graph(topology):
    edges = [(0, 1), (1, 2), (2, 3)] if topology == "explicit" else []
    g = make_comm_graph(topology, 4, rng=np.random.default_rng(0), edges=edges)
    assert g.is_connected() and g.n == 4
