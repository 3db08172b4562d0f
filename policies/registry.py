"""Names that other floors look up: the Gymnasium env ids and the policy names.

Env ids (registered with Gymnasium when :mod:`policies` is imported):

* ``mps/TerrainNav-v0`` - the thesis state (eq. 3.20), :mod:`policies.env` variant ``thesis``.
* ``mps/TerrainNavPatch-v0`` - the richer ``patch`` state, compared against it in docs/rl.md.
* ``mps/TerrainNavPhysics-v0`` - the thesis state, each decision driven by the MuJoCo UGV
  (``sim.nav_physics``; a string entry point, so this floor never imports sim; ``gymnasium.make``
  imports it on demand).

``gymnasium.make(ENV_ID, size=50, source="eval")`` passes keywords to :class:`policies.env.NavConfig`.
"""

from __future__ import annotations

import gymnasium as gym

from models.registry import Registry

#: Env id -> observation variant (a name of :data:`policies.env.OBSERVATIONS`).
ENV_IDS: Registry[str] = Registry(
    "env id",
    {
        "mps/TerrainNav-v0": "thesis",
        "mps/TerrainNavPatch-v0": "patch",
    },
    field="env_id",
)


#: Env id -> (entry point on a higher floor, observation variant).
PHYSICS_ENV_IDS: dict[str, tuple[str, str]] = {
    "mps/TerrainNavPhysics-v0": ("sim.nav_physics:TerrainNavPhysicsEnv", "thesis"),
}


def register_envs() -> None:
    """Register every id of :data:`ENV_IDS` and :data:`PHYSICS_ENV_IDS` with Gymnasium (idempotent)."""
    entries = {env_id: ("policies.env:TerrainNavEnv", v) for env_id, v in ENV_IDS.items()}
    for env_id, (entry_point, variant) in {**entries, **PHYSICS_ENV_IDS}.items():
        if env_id not in gym.registry:
            gym.register(
                env_id,
                entry_point=entry_point,
                kwargs={"variant": variant},
                disable_env_checker=True,
            )
