"""Signal every long-running ``mps`` command at many moments; count how each ended (docs/reliability.md).

    PYTHONPATH=. python scripts/bench_signals.py --trials 12 --out out/bench_signals.json

Per command (``run``, ``sim``, ``validate``, ``train``, ``sweep`` on tiny inputs): one unsignalled
run measures the wall time T from "handlers in place" (sim.interrupt_probe) to exit; then ``trials``
runs get a signal at delays spread evenly over [0, 1.1 T] (SIGINT and SIGTERM alternately), every
second trial followed by two more signals 0.15 s apart (the finalisation must survive them). Each
trial records the exit status, whether stderr was the one line ``mps <command>: interrupted``, and
whether the folder's outputs are finalised or absent: for ``run``/``sim`` sim.report.audit_run_folder
(complete manifest listing exactly the files, each readable: summary parses, MCAP to its footer, MP4
decodes); for the others, each JSON output parses and no temporary file is left. A trial whose
signal met the interpreter's teardown after the command had finished (the unsignalled exit status, no
stderr, outputs complete) counts as "had finished"; anything else that is not exit 130 with the one
line, or outputs not finalised or absent, is listed under ``problems``. ``--determinism`` also runs
``run`` twice into two folders and compares the MCAP messages, summary.json and map.png.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import signal
import sys
import tempfile
import time
from pathlib import Path

from sim.interrupt_probe import MomentMissed, finish, handlers_in_place, signal_again, spawn_mps, wait_for

#: The tiny scenario every signalled command runs (scripts/bench_signals.toml).
SMALL = (Path(__file__).resolve().parent / "bench_signals.toml").read_text(encoding="utf-8")


def commands(work: Path) -> dict[str, list[str]]:
    """The argument lists (without --out) of each command, on tiny inputs written into ``work``."""
    scenario = work / "small.toml"
    scenario.write_text(SMALL)
    sweep = work / "sweep.toml"
    sweep.write_text(f'name = "sig"\nbase = "{scenario.name}"\ncommand = "plan"\nseeds = 6\n')
    return {
        "run": ["run", str(scenario), "--duration", "3", "--no-render", "--quiet"],
        "sim": ["sim", str(scenario), "--duration", "3", "--size", "160x128", "--fps", "10", "--quiet"],
        "validate": "validate --controller astar --dem flat --size 12 --episodes 2 --quiet".split(),
        "train": ["train", "q", "--size", "6", "--steps", "1000", "--quiet"],
        "sweep": ["sweep", str(sweep), "--workers", "0", "--quiet"],
    }


def judge(command: str, out: Path) -> tuple[bool, str | None]:
    """Are the folder's outputs finalised or absent? (ok, problem)."""
    if not out.exists():
        return True, None
    partial = [p.name for p in out.rglob(".*partial*")]
    if partial:
        return False, f"temporary files left: {partial}"
    if command in ("run", "sim"):
        from sim.report import audit_run_folder

        audit = audit_run_folder(out)
        return audit["ok"], audit["problem"]
    for p in out.rglob("*.json"):
        try:
            json.loads(p.read_text())
        except ValueError as exc:
            return False, f"{p.name}: {exc}"
    return True, None


def trial(args: list[str], out: Path, delay_s: float | None, sig: int, repeats: int) -> dict:
    """One spawn of ``args --out out``; a signal ``delay_s`` after the handlers are in place."""
    proc = spawn_mps([*args, "--out", str(out)])
    try:
        wait_for(proc, lambda: handlers_in_place(proc), poll_s=0.001)
    except MomentMissed as exc:
        return {"delay_s": delay_s, "missed": str(exc)}
    t0 = t_sig = time.monotonic()
    if delay_s is not None:
        time.sleep(delay_s)
        if proc.poll() is None:
            t_sig = time.monotonic()
            proc.send_signal(sig)
            repeats = signal_again(proc, sig, times=repeats, every_s=0.15)
        else:
            repeats = -1  # finished before the signal
    outcome = finish(proc)
    wall = time.monotonic() - t0
    after = time.monotonic() - t_sig
    ok, problem = judge(args[0], out)
    return {
        "delay_s": None if delay_s is None else round(delay_s, 3),
        "signal": signal.Signals(sig).name,
        "extra_signals": repeats,
        "returncode": outcome.returncode,
        "one_line_130": outcome.clean(args[0]),
        "stderr": list(outcome.stderr_lines[-3:]),
        "outputs_ok": ok,
        "problem": problem,
        "wall_s": round(wall, 3),
        "exit_after_signal_s": round(after, 3),
    }


def _json_diff(a, b, path: str = "") -> list[str]:
    if isinstance(a, dict) and isinstance(b, dict):
        return [d for k in sorted(set(a) | set(b)) for d in _json_diff(a.get(k), b.get(k), f"{path}.{k}")]
    if isinstance(a, list) and isinstance(b, list) and len(a) == len(b):
        return [
            d for i, (u, v) in enumerate(zip(a, b, strict=True)) for d in _json_diff(u, v, f"{path}[{i}]")
        ]
    return [] if a == b else [path]


def determinism(args: list[str], work: Path) -> dict:
    """Run ``args`` twice into two folders; compare the MCAP messages, summary.json and map.png."""
    import hashlib

    from mcap.reader import make_reader

    outs = [work / "det-a", work / "det-b"]
    codes = [finish(spawn_mps([*args, "--out", str(o)])).returncode for o in outs]

    def messages(path: Path) -> list:
        with open(path, "rb") as fh:
            return [(c.topic, m.log_time, m.data) for _, c, m in make_reader(fh).iter_messages()]

    a, b = (messages(o / "run.mcap") for o in outs)
    differing = [
        (x[0], _json_diff(json.loads(x[2]), json.loads(y[2]))) for x, y in zip(a, b, strict=False) if x != y
    ]
    sa, sb = (json.loads((o / "summary.json").read_text()) for o in outs)
    png = {hashlib.sha256((o / "map.png").read_bytes()).hexdigest() for o in outs}
    return {
        "returncodes": codes,
        "messages": [len(a), len(b)],
        "identical_messages": sum(1 for x, y in zip(a, b, strict=False) if x == y),
        "differing_messages": differing,
        "summary_fields_differing": _json_diff(sa, sb),
        "map_png_identical": len(png) == 1,
    }


def main(argv: list[str] | None = None) -> int:
    """Run the trials; write the JSON; print one line per command."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--trials", type=int, default=12, help="signalled runs per command (default 12)")
    ap.add_argument("--commands", default="run,sim,validate,train,sweep", help="comma-separated subset")
    ap.add_argument("--out", type=Path, default=Path("out/bench_signals.json"))
    ap.add_argument("--determinism", action="store_true", help="also run `run` twice and compare the outputs")
    a = ap.parse_args(argv)
    results: dict = {
        "command": "python scripts/bench_signals.py " + " ".join(sys.argv[1:] if argv is None else argv),
        "machine": f"{platform.node()} {platform.machine()}, {os.cpu_count()} cores",
        "commands": {},
    }
    with tempfile.TemporaryDirectory(prefix="mps-bench-signals-") as tmp:
        work = Path(tmp)
        cmds = commands(work)
        for name in a.commands.split(","):
            args = cmds[name]
            base = trial(args, work / f"{name}-base", None, signal.SIGINT, 0)
            span = max(0.5, base["wall_s"])
            rows = []
            for k in range(a.trials):
                delay = 1.1 * span * k / max(1, a.trials - 1)
                sig = signal.SIGINT if k % 2 == 0 else signal.SIGTERM
                rows.append(trial(args, work / f"{name}-{k}", delay, sig, repeats=2 if k % 4 >= 2 else 0))
            signalled = [r for r in rows if r.get("extra_signals", -1) >= 0]
            for r in signalled:  # the command had finished: the signal met interpreter teardown
                r["finished_first"] = (
                    not r["one_line_130"]
                    and r["returncode"] == base["returncode"]
                    and not r["stderr"]
                    and r["outputs_ok"]
                )
            summary = {
                "unsignalled_wall_s": base["wall_s"],
                "unsignalled_returncode": base["returncode"],
                "trials": len(rows),
                "signalled_while_running": len(signalled),
                "with_extra_signals": sum(1 for r in signalled if r["extra_signals"] > 0),
                "exit_130_one_line": sum(1 for r in signalled if r["one_line_130"]),
                "finished_first": sum(1 for r in signalled if r["finished_first"]),
                "outputs_ok": sum(1 for r in rows if r.get("outputs_ok")),
                "problems": [
                    r
                    for r in rows
                    if not r.get("outputs_ok")
                    or (r in signalled and not r["one_line_130"] and not r["finished_first"])
                ],
            }
            results["commands"][name] = {"summary": summary, "trials": rows}
            print(
                f"{name}: {summary['signalled_while_running']} signalled while running "
                f"({summary['with_extra_signals']} with 2 more signals), "
                f"{summary['exit_130_one_line']} exit 130 with one line, {summary['finished_first']} had "
                f"finished (teardown), {len(summary['problems'])} problems, outputs finalised or absent "
                f"in {summary['outputs_ok']}/{len(rows)}; "
                f"unsignalled run {base['wall_s']:.1f} s",
                flush=True,
            )
        if a.determinism:
            det = determinism(cmds["run"], work)
            results["determinism"] = det
            print(
                f"determinism: {det['identical_messages']}/{det['messages'][0]} MCAP messages identical; "
                f"differing: {det['differing_messages']}; summary fields differing: "
                f"{det['summary_fields_differing']}; map.png identical: {det['map_png_identical']}",
                flush=True,
            )
    a.out.parent.mkdir(parents=True, exist_ok=True)
    a.out.write_text(json.dumps(results, indent=1) + "\n")
    print(f"wrote {a.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
