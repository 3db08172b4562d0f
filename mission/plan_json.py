"""The ``plan.json`` document of a planned mission (SCENARIO.md), built from a :class:`mission.plan.Plan`."""

from __future__ import annotations

import math

from mission.plan import Plan


def _r(x: float, nd: int = 4) -> float | None:
    """Round for JSON; infinities become None (JSON has no inf)."""
    return None if not math.isfinite(x) else round(float(x), nd)


def plan_to_json(plan: Plan) -> dict:
    """Build the ``plan.json`` document of SCENARIO.md, plus documented extra fields.

    Extras (docs/planning.md): ``score_estimated`` (IACA's score on the bid estimates),
    ``iaca.extra_rounds``, ``iaca.messages_lost``, ``iaca.auctions`` (auctions run, re-runs
    included) and ``iaca.all_auctions`` (iterations, rounds, messages, estimator legs summed over
    them; the top-level counts are the kept auction's), ``estimator`` {name, budget_s, legs,
    unsolved, time_s}, ``assessment`` {threshold, settled, gaps, reruns: [{index, agent, gap,
    estimate_m, astar_m, budget_s, exceeded}]}, per agent ``astar_m`` and (UAVs) ``altitude_m``,
    ``avoidance`` {holds, promotions, ticks, status, success, sum_of_costs, makespan}, ``comm``
    {topology, edges, diameter}, ``warnings``.
    """
    s, it, a = plan.scenario, plan.iaca, plan.assessment
    agents = {}
    for name, ap in plan.agents.items():
        d = {
            "kind": ap.kind,
            "bundle": list(ap.bundle),
            "estimate_m": _r(ap.estimate_m),
            "length_m": _r(ap.length_m),
            "path": [[_r(x, 6), _r(y, 6)] for x, y in ap.path],
            "cells": [[int(r), int(c), int(t)] for r, c, t in ap.cells],
            "astar_m": _r(ap.astar_m),
        }
        if ap.altitude_m is not None:
            d["altitude_m"] = _r(ap.altitude_m)
        agents[name] = d
    av = plan.avoidance
    avoidance = {
        "conflicts": 0,
        "replans": 0,
        "holds": 0,
        "promotions": 0,
        "ticks": 0,
        "status": "ok",
        "success": True,
        "sum_of_costs": 0,
        "makespan": 0,
    }
    if av is not None:
        avoidance = {
            "conflicts": av.conflicts,
            "replans": av.replans,
            "holds": av.holds,
            "promotions": av.promotions,
            "ticks": av.ticks,
            "status": av.status,
            "success": av.success,
            "sum_of_costs": av.sum_of_costs,
            "makespan": av.makespan,
        }
    return {
        "scenario": s.name,
        "seed": s.seed,
        "allocation": {n: list(ap.bundle) for n, ap in plan.agents.items() if ap.bundle},
        "unassigned": list(plan.unassigned),
        "score": _r(plan.score),
        "iaca": {
            "iterations": it.iterations,
            "consensus_rounds": it.consensus_rounds,
            "messages": it.messages,
            "reruns": len(a.reruns),
            "extra_rounds": it.extra_rounds,
            "messages_lost": it.messages_lost,
            "auctions": plan.totals["auctions"],
            "all_auctions": {k: v for k, v in plan.totals.items() if k != "auctions"},
        },
        "agents": agents,
        "avoidance": avoidance,
        "wall_time_s": _r(plan.wall_time_s, 3),
        "score_estimated": _r(it.score),
        "estimator": {
            "name": plan.estimator.name,
            "budget_s": _r(plan.estimator.budget_s, 6),
            "legs": plan.estimator.legs,
            "unsolved": plan.estimator.unsolved,
            "time_s": _r(plan.estimator.time_s, 4),
        },
        "assessment": {
            "threshold": s.allocation.sa_threshold,
            "settled": a.settled,
            "gaps": {n: _r(g) for n, g in a.gaps.items()},
            "reruns": [
                {
                    "index": r.index,
                    "agent": r.agent,
                    "gap": _r(r.gap),
                    "estimate_m": _r(r.estimate_m),
                    "astar_m": _r(r.astar_m),
                    "budget_s": _r(r.budget_s, 6),
                    "exceeded": list(r.exceeded),
                }
                for r in a.reruns
            ],
        },
        "comm": {
            "topology": s.comm.topology,
            "edges": [list(e) for e in sorted(plan.graph.edges)],
            "diameter": plan.graph.diameter(),
        },
        "warnings": list(plan.warnings),
    }
