"""Benchmark: physics real-time factor of 2 UGVs + 2 UAVs on a 256 x 256 heightfield, and render fps.

Usage::

    .venv/bin/python -m scripts.bench_sim [--out out/bench_sim.json] [--sim-s 20] [--repeats 3]
        [--baseline] [--frames 60] [--no-render] [--against REV [--against-python PY] [--python PY]]

Measured in one process, single thread (BLAS/OpenMP pinned to 1 thread, MuJoCo steps on one core), on
the built-in real DEM (a 256 x 256 crop of 1 m LiDAR, ~23 m relief) and on a seeded procedural tile:

- ``physics_only``: the world stepped with the controls held at zero (UAV motors at hover thrust);
- ``with_controllers``: the same world with every route follower running at 50 Hz (the issue's figure;
  goal >= 50x real time);
- ``with_controllers_and_log``: the same plus the MCAP log of `mps sim` (/tf and /imu at 50 Hz);
- ``procedural``: physics_only and with_controllers on the procedural tile;
- ``baseline`` (``--baseline``): the same two figures with the round-1 contact settings
  (``BASELINE_SCENE``: BVH midphase on, solver warm start on, no airborne contact culling) and the
  speed-up of today's settings over them, each pair measured interleaved in this process;
- ``against`` (``--against REV``): this tree's bench and git revision REV's (its own code, extracted
  with ``git archive``; the built-in DEM linked in) run in turns as child processes, ``--repeats`` each
  (``--sim-s``, no render), best of each, and the speed-up of this tree over REV. ``--python`` /
  ``--against-python`` pick the interpreters (e.g. two venvs with different MuJoCo releases). For code
  changes, which one process cannot hold twice;
- render: frames/s of one 640 x 480 offscreen view (overview, follow), of the composited frame and of a
  video frame (rendered and encoded), today's render pipeline beside round 1's (``run_render``).

Each figure is the best of ``--repeats`` runs (this machine is shared: the best run is the one least
disturbed). ``real_time_factor`` is sim time over wall-clock time; ``cpu_real_time_factor`` is sim time
over this process's CPU time, i.e. the time it actually had a core, which other jobs on a shared machine
do not inflate. Ratios (``controller_overhead``, ``log_overhead``, ``baseline.speedup``) hold across
machines; absolute figures depend on this CPU. When the built-in DEM is missing the DEM figures fall back
on a procedural tile (named in the JSON).
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")
os.environ.setdefault("MUJOCO_GL", "egl")

import argparse  # noqa: E402
import json  # noqa: E402
import math  # noqa: E402
import platform  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

REPO = Path(__file__).resolve().parents[1]


def bench_terrain(size: int = 256):
    """A size x size tile of 1 m cells: the built-in DEM crop, or procedural when it is missing."""
    from models.errors import TerrainError
    from models.terrain import procedural

    try:
        from models.dem import terrain_from_source

        return terrain_from_source("builtin", cell_size=1.0, size=(size, size), offset=(72.0, 72.0))
    except (ImportError, TerrainError):
        return procedural(size, size, 1.0, rng=np.random.default_rng(0), relief_m=6.0)


def routes(terrain) -> dict[str, tuple[str, list[tuple[float, float]]]]:
    """Two UGV loops and two UAV legs near the tile centre (metres)."""
    w, d = terrain.extent_m
    cx, cy = w / 2, d / 2
    return {
        "ugv1": ("ugv", [(cx - 10, cy - 10), (cx + 10, cy - 10), (cx + 10, cy + 10), (cx - 10, cy + 10)]),
        "ugv2": ("ugv", [(cx - 10, cy + 14), (cx + 12, cy + 14), (cx + 12, cy - 14)]),
        "uav1": ("uav", [(cx + 30, cy), (cx + 30, cy + 30), (cx - 30, cy + 30)]),
        "uav2": ("uav", [(cx - 30, cy), (cx - 30, cy - 30), (cx + 30, cy - 30)]),
    }


def procedural_terrain(size: int = 256):
    """A seeded size x size procedural tile of 1 m cells with 8 m of relief."""
    from models.terrain import procedural

    return procedural(size, size, 1.0, rng=np.random.default_rng(0), relief_m=8.0)


def baseline_scene():
    """The round-1 contact settings (midphase and warm start on, no airborne culling), for ``--baseline``."""
    from dataclasses import replace

    from models.scene import SceneOptions

    return replace(SceneOptions(), midphase=True, warmstart=True, airborne_clearance_m=None)


def build(terrain, options=None, rates=None):
    """The world with the four robots placed at the start of their routes (``options``: SceneOptions).

    ``rates`` (sim.rates.Rates): another physics step (``--physics-dt``); default the project's 2 ms.
    """
    from models.scene import RobotPlacement, SceneOptions
    from sim.world import DEFAULT_RATES, World

    placements = []
    for name, (kind, pts) in routes(terrain).items():
        (x0, y0), (x1, y1) = pts[0], pts[1]
        placements.append(RobotPlacement(name, kind, x0, y0, math.atan2(y1 - y0, x1 - x0)))
    return World.build(terrain, placements, options=options or SceneOptions(), rates=rates or DEFAULT_RATES)


def _figures(sim_s: float, wall: float, cpu: float) -> dict:
    return {
        "sim_s": sim_s,
        "wall_s": wall,
        "cpu_s": cpu,
        "real_time_factor": sim_s / wall,
        "cpu_real_time_factor": sim_s / cpu,
    }


def run_physics_only(terrain, sim_s: float, options=None) -> dict:
    """Step with zero wheel speeds and hover thrust: the cost of the physics alone."""
    world = build(terrain, options)
    for n in world.robots:
        lo, hi = world.ctrl_range(n)
        if world.kind(n) == "uav":
            hover = world.mass(n) * 9.81 / len(lo)
            world.set_controls(n, np.clip(np.full(len(lo), hover), lo, hi))
        else:
            world.set_controls(n, np.zeros(len(lo)))
    ticks = round(sim_s * world.rates.control_hz)
    t0, c0 = time.perf_counter(), time.process_time()
    for _ in range(ticks):
        world.step_control()
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    return _figures(world.time_s, wall, cpu)


def run_controlled(terrain, sim_s: float, log_path: Path | None = None, options=None, rates=None) -> dict:
    """Step with every follower running (and, with ``log_path``, the MCAP log of `mps sim`)."""
    from sim.follower import make_follower
    from sim.recorder import Recorder

    world = build(terrain, options, rates)
    followers = {}
    for name, (kind, pts) in routes(terrain).items():
        kw = {"altitude": 10.0} if kind == "uav" else {}
        f = make_follower(world, name, speed=1.5 if kind == "ugv" else 4.0, **kw)
        f.set_route(pts)
        followers[name] = f
    rec = Recorder(log_path) if log_path is not None else None
    ticks = round(sim_s * world.rates.control_hz)
    t0, c0 = time.perf_counter(), time.process_time()
    try:
        for _ in range(ticks):
            if rec is not None:
                t = world.time_s
                poses = {n: world.pose(n) for n in world.robots}
                rec.log_transforms(t, {n: (p.position, p.quat) for n, p in poses.items()})
                for n in world.robots:
                    imu = world.imu(n)
                    rec.log_imu(t, n, imu.accel, imu.gyro, imu.orientation)
            for f in followers.values():
                f.update()
            world.step_control()
    finally:
        if rec is not None:
            rec.close()
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    return _figures(world.time_s, wall, cpu) | {
        "routes_done": sorted(n for n, f in followers.items() if f.done),
        "max_cross_track_m": {n: round(f.max_cross_track_error_m, 3) for n, f in followers.items()},
        "end_xyz": {n: [round(float(v), 4) for v in world.pose(n).position] for n in world.robots},
    }


def best_of(fn, repeats: int) -> dict:
    """The run with the highest real-time factor among ``repeats`` (the least disturbed one)."""
    runs = [fn() for _ in range(max(1, repeats))]
    best = max(runs, key=lambda r: r["real_time_factor"])
    return best | {
        "cpu_real_time_factor": max(r["cpu_real_time_factor"] for r in runs),
        "repeats": len(runs),
        "real_time_factor_runs": [round(r["real_time_factor"], 1) for r in runs],
    }


def interleaved(fns: dict, repeats: int) -> dict:
    """``best_of`` for several measurements, run in turns so that machine load hits them alike."""
    runs: dict[str, list[dict]] = {k: [] for k in fns}
    for _ in range(max(1, repeats)):
        for k, fn in fns.items():
            runs[k].append(fn())
    out = {}
    for k, rs in runs.items():
        best = max(rs, key=lambda r: r["real_time_factor"])
        out[k] = best | {
            "cpu_real_time_factor": max(r["cpu_real_time_factor"] for r in rs),
            "repeats": len(rs),
            "real_time_factor_runs": [round(r["real_time_factor"], 1) for r in rs],
        }
    return out


def run_render(terrain, frames: int) -> dict:
    """Frames/s of the 640 x 480 views and frames, today's pipeline beside round 1's, same world.

    ``round1``: the physics model as it is (checker terrain, the 2-vertex-per-cell lattice drawn,
    MuJoCo's default 28-slice shapes, the overview drawn whole every frame). ``today``: the DEM
    texture, the drawn lattice at cell corners (sim.video.render_model), 12-slice shapes and the
    cached static overview. ``video_frame_fps`` adds the MP4 encoding of each frame (sim.video.FrameJob,
    in this process; a run does it in the render process). One after the other, ``frames`` each.
    """
    import tempfile
    from dataclasses import replace

    import mujoco

    from models.scene import SceneOptions
    from sim.render import FollowTarget, OffscreenRenderer, RenderConfig
    from sim.video import FrameJob, FrameRequest, render_model

    w, d = terrain.extent_m
    area = (0.0, 0.0, w, d, 0.0, float(terrain.height.max()))
    ground = lambda x, y: float(terrain.height_at(x, y))  # noqa: E731
    today_cfg = RenderConfig()
    round1_cfg = replace(today_cfg, cache_static_overview=False, shape_slices=28)
    plain = build(terrain)
    textured = build(terrain, SceneOptions(terrain_texture=True))
    setups = {
        "round1": (plain.model, plain, round1_cfg),
        "today": (render_model(textured), textured, today_cfg),
    }
    out = {"width": 640, "height": 480, "backend": os.environ.get("MUJOCO_GL")}
    for label, (model, world, cfg) in setups.items():
        data = mujoco.MjData(model)
        data.qpos[:] = world.data.qpos
        mujoco.mj_forward(model, data)
        p = world.pose("ugv1")
        target = FollowTarget(tuple(p.position), p.yaw, "ugv1")
        res = {}
        with OffscreenRenderer(model, area=area, config=cfg, ground=ground) as ren:
            ren.overview(data)  # warm-up: context, texture upload, the cached static overview
            for name, fn in (
                ("overview_fps", lambda r=ren, dd=data: r.overview(dd)),
                ("follow_fps", lambda r=ren, dd=data, tg=target: r.follow(dd, tg)),
                ("frame_fps", lambda r=ren, dd=data, tg=target: r.frame(dd, follow=tg, caption="bench")),
            ):
                t0 = time.perf_counter()
                for _ in range(frames):
                    fn()
                res[name] = round(frames / (time.perf_counter() - t0), 1)
        with tempfile.TemporaryDirectory() as tmp:
            job = FrameJob(model, terrain, Path(tmp) / "v.mp4", cfg, 80)
            req = FrameRequest(0.0, data.qpos.copy(), target, None, "bench", False)
            job.render(req)
            t0 = time.perf_counter()
            for _ in range(frames):
                job.render(req)
            res["video_frame_fps"] = round(frames / (time.perf_counter() - t0), 1)
            job.close()
        out[label] = res
    out["speedup"] = {k: round(out["today"][k] / out["round1"][k], 2) for k in out["today"]}
    return out


AGAINST_KEYS = {  # figure -> path in a bench report
    "dem_with_controllers": ("with_controllers",),
    "dem_physics_only": ("physics_only",),
    "procedural_with_controllers": ("procedural", "with_controllers"),
}


def _child_bench(tree: Path, python: str, sim_s: float, out: Path) -> dict:
    """One run of ``scripts.bench_sim`` in ``tree`` with ``python`` (no render, one repeat); its report."""
    env = dict(os.environ, PYTHONPATH=str(tree))
    cmd = [python, "-m", "scripts.bench_sim", "--sim-s", str(sim_s), "--repeats", "1", "--no-render"]
    subprocess.run([*cmd, "--out", str(out)], cwd=tree, env=env, check=True, capture_output=True)
    return json.loads(out.read_text(encoding="utf-8"))


def run_against(rev: str, sim_s: float, repeats: int, python: str, against_python: str) -> dict:
    """Revision ``rev``'s bench and this tree's in turns (child processes); best of each, speed-up."""
    import io
    import shutil
    import tarfile

    python, against_python = os.path.abspath(python), os.path.abspath(against_python)  # runs elsewhere
    with tempfile.TemporaryDirectory() as tmp:
        old = Path(tmp) / "old"
        old.mkdir()
        tar = subprocess.run(["git", "-C", str(REPO), "archive", rev], check=True, capture_output=True).stdout
        with tarfile.open(fileobj=io.BytesIO(tar)) as tf:
            tf.extractall(old, filter="data")
        data = REPO / "models" / "data"  # git-ignored (the built-in DEM): the same files for both
        if data.is_dir() and not (old / "models" / "data").exists():
            shutil.copytree(data, old / "models" / "data")
        runs: dict[str, list[dict]] = {"before": [], "after": []}
        for r in range(max(1, repeats)):
            for label, tree, py in (("before", old, against_python), ("after", REPO, python)):
                runs[label].append(_child_bench(tree, py, sim_s, Path(tmp) / f"{label}{r}.json"))

    def pick(rep: dict, path: tuple[str, ...]) -> dict:
        for k in path:
            rep = rep[k]
        return rep

    out: dict = {"rev": rev, "python": python, "against_python": against_python, "repeats": repeats}
    for label, reps in runs.items():
        out[label] = {
            key: {
                "real_time_factor": max(pick(x, path)["real_time_factor"] for x in reps),
                "cpu_real_time_factor": max(pick(x, path)["cpu_real_time_factor"] for x in reps),
                "cpu_runs": [round(pick(x, path)["cpu_real_time_factor"], 1) for x in reps],
            }
            for key, path in AGAINST_KEYS.items()
        }
        out[label]["end_xyz"] = reps[-1]["with_controllers"].get("end_xyz")
    out["speedup"] = {
        key: {
            k: out["after"][key][f] / out["before"][key][f]
            for k, f in (("wall", "real_time_factor"), ("cpu", "cpu_real_time_factor"))
        }
        for key in AGAINST_KEYS
    }
    return out


def _settings(options) -> dict:
    return {
        k: getattr(options, k)
        for k in (
            "timestep",
            "integrator",
            "cone",
            "impratio",
            "samples_per_cell",
            "midphase",
            "warmstart",
            "airborne_clearance_m",
        )
    }


def main(argv: list[str] | None = None) -> int:
    """Run every measurement and write the JSON report."""
    from models.scene import SceneOptions

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=str(REPO / "out" / "bench_sim.json"), help="JSON report path")
    ap.add_argument("--sim-s", type=float, default=20.0, help="sim seconds per physics measurement")
    ap.add_argument("--repeats", type=int, default=3, help="runs per figure; the best is reported")
    ap.add_argument("--baseline", action="store_true", help="also measure the round-1 contact settings")
    ap.add_argument("--frames", type=int, default=60, help="frames per render measurement")
    ap.add_argument("--cells", type=int, default=256, help="heightfield size in cells (square)")
    ap.add_argument("--no-render", action="store_true", help="skip the render measurement")
    ap.add_argument(
        "--physics-dt",
        type=float,
        default=None,
        metavar="S",
        help="also run the DEM with controllers at this physics step (s), interleaved with the 2 ms one",
    )
    ap.add_argument("--against", metavar="REV", help="also run revision REV's bench in turns with this one")
    ap.add_argument("--python", default=sys.executable, help="interpreter of this tree's runs (--against)")
    ap.add_argument("--against-python", default=None, metavar="PY", help="interpreter of REV's runs")
    args = ap.parse_args(argv)

    terrain = bench_terrain(args.cells)
    proc = procedural_terrain(args.cells)
    now, base = SceneOptions(), baseline_scene()
    sim_s, reps = args.sim_s, args.repeats

    def tinfo(t) -> dict:
        return {
            "name": t.name,
            "cells": list(t.shape),
            "cell_size_m": t.cell_size,
            "relief_m": round(t.relief_m, 2),
        }

    report: dict = {
        "benchmark": "bench_sim",
        "machine": {
            "python": platform.python_version(),
            "platform": platform.platform(),
            "cpu_count": os.cpu_count(),
            "load_average": list(os.getloadavg()) if hasattr(os, "getloadavg") else None,
        },
        "settings": _settings(now),
        "terrain": tinfo(terrain),
        "robots": {n: k for n, (k, _) in routes(terrain).items()},
    }
    fns = {
        "physics_only": lambda: run_physics_only(terrain, sim_s, now),
        "with_controllers": lambda: run_controlled(terrain, sim_s, options=now),
        "proc_physics_only": lambda: run_physics_only(proc, sim_s, now),
        "proc_with_controllers": lambda: run_controlled(proc, sim_s, options=now),
    }
    if args.baseline:
        fns |= {
            "base_physics_only": lambda: run_physics_only(terrain, sim_s, base),
            "base_with_controllers": lambda: run_controlled(terrain, sim_s, options=base),
            "base_proc_physics_only": lambda: run_physics_only(proc, sim_s, base),
            "base_proc_with_controllers": lambda: run_controlled(proc, sim_s, options=base),
        }
    if args.physics_dt is not None:
        from sim.rates import Rates

        other = Rates(physics_dt=args.physics_dt)
        fns["dt_with_controllers"] = lambda: run_controlled(terrain, sim_s, options=now, rates=other)
    res = interleaved(fns, reps)
    with tempfile.TemporaryDirectory() as tmp:
        logged = best_of(lambda: run_controlled(terrain, sim_s, Path(tmp) / "bench.mcap", options=now), reps)
    phys, ctrl = res["physics_only"], res["with_controllers"]
    report["physics_only"] = phys
    report["with_controllers"] = ctrl
    report["with_controllers_and_log"] = logged
    report["controller_overhead"] = phys["real_time_factor"] / ctrl["real_time_factor"]
    report["log_overhead"] = ctrl["real_time_factor"] / logged["real_time_factor"]
    report["procedural"] = {
        "terrain": tinfo(proc),
        "physics_only": res["proc_physics_only"],
        "with_controllers": res["proc_with_controllers"],
    }
    if args.baseline:
        pairs = {
            "dem_physics_only": ("physics_only", "base_physics_only"),
            "dem_with_controllers": ("with_controllers", "base_with_controllers"),
            "procedural_physics_only": ("proc_physics_only", "base_proc_physics_only"),
            "procedural_with_controllers": ("proc_with_controllers", "base_proc_with_controllers"),
        }
        report["baseline"] = {
            "settings": _settings(base),
            "dem": {
                "physics_only": res["base_physics_only"],
                "with_controllers": res["base_with_controllers"],
            },
            "procedural": {
                "physics_only": res["base_proc_physics_only"],
                "with_controllers": res["base_proc_with_controllers"],
            },
            "speedup": {  # today's settings over the baseline; CPU time is the steadier of the two
                k: {
                    "wall": res[a]["real_time_factor"] / res[b]["real_time_factor"],
                    "cpu": res[a]["cpu_real_time_factor"] / res[b]["cpu_real_time_factor"],
                }
                for k, (a, b) in pairs.items()
            },
        }
    if args.physics_dt is not None:
        a, b = res["dt_with_controllers"], res["with_controllers"]
        moved = {  # how far each robot ends from where it ends at 2 ms (m)
            n: math.dist(a["end_xyz"][n], b["end_xyz"][n]) for n in b["end_xyz"]
        }
        report["physics_dt"] = {
            "physics_dt_s": args.physics_dt,
            "with_controllers": a,
            "speedup": {
                "wall": a["real_time_factor"] / b["real_time_factor"],
                "cpu": a["cpu_real_time_factor"] / b["cpu_real_time_factor"],
            },
            "end_difference_m": moved,
        }
    report["goal_real_time_factor"] = 50.0
    report["meets_goal"] = ctrl["real_time_factor"] >= 50.0
    report["meets_goal_cpu"] = ctrl["cpu_real_time_factor"] >= 50.0
    if args.against:
        report["against"] = run_against(
            args.against, sim_s, reps, args.python, args.against_python or args.python
        )
    if not args.no_render:
        report["render"] = run_render(terrain, args.frames)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(report, indent=2) + "\n", encoding="utf-8")
    summary = {
        "dem": {k: round(report[k]["real_time_factor"], 1) for k in ("physics_only", "with_controllers")},
        "dem_cpu": {
            k: round(report[k]["cpu_real_time_factor"], 1) for k in ("physics_only", "with_controllers")
        },
        "procedural": {
            k: round(report["procedural"][k]["real_time_factor"], 1)
            for k in ("physics_only", "with_controllers")
        },
        "controller_overhead": round(report["controller_overhead"], 3),
        "log_overhead": round(report["log_overhead"], 3),
    }
    if args.baseline:
        summary["speedup_vs_baseline"] = {
            k: {kk: round(vv, 3) for kk, vv in v.items()} for k, v in report["baseline"]["speedup"].items()
        }
    if args.physics_dt is not None:
        pdt = report["physics_dt"]
        summary["physics_dt"] = {
            "dt_s": args.physics_dt,
            "with_controllers": round(pdt["with_controllers"]["real_time_factor"], 1),
            "with_controllers_cpu": round(pdt["with_controllers"]["cpu_real_time_factor"], 1),
            "speedup": {k: round(v, 3) for k, v in pdt["speedup"].items()},
            "end_difference_m": {k: round(v, 3) for k, v in pdt["end_difference_m"].items()},
        }
    if args.against:
        ag = report["against"]
        summary["against"] = {
            "rev": ag["rev"],
            **{
                label: {k: round(ag[label][k]["cpu_real_time_factor"], 1) for k in AGAINST_KEYS}
                for label in ("before", "after")
            },
            "speedup": {k: {kk: round(vv, 3) for kk, vv in v.items()} for k, v in ag["speedup"].items()},
        }
    print(json.dumps(summary | {"render": report.get("render")}, indent=2))
    print(f"wrote {out}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
