"""What every ``mps validate --workers`` worker needs, made once in the fork server (sim.validation_pool).

The fork server imports this module (its ``preload``): sim.validation (MuJoCo, the policies, the
planners) and the fuzzy model's tau lookup table (mission.fuzzy.build_table, cached per process, about
7 s on a busy 2-core machine), so each worker forked from the server has them instead of building the
table itself. Imported anywhere else it costs the table once, which every tau map reads anyway.
"""

from __future__ import annotations

import numpy as np

import sim.validation  # noqa: F401  (the worker's code, imported once in the server)
from mission.fuzzy import FuzzyModel

FuzzyModel().tau(np.zeros(1), np.zeros(1))  # builds and caches the default model's table
