# SPDX-License-Identifier: GPL-3.0-or-later
"""The batch command: `blender -c aesthetic_edits ...` (registered by the extension) and the console entry point
`aesthetic-edits ...` run this same `main(argv)`.

    apply --script STYLE.toml (--output OUT_DIR | --in-place) [--dry-run] [--jobs N] [--timeout S]
          [--dask SCHEDULER_ADDRESS] [--report-dir DIR] SHOT.blend ...
    shot  --script STYLE.toml (--output OUT.blend | --in-place) --report REPORT.json [--dry-run] SHOT.blend
    check --script STYLE.toml

`apply` checks the script before any shot is opened, then runs every shot as its own `shot` process (a pool
bounded by the cores, or one Dask task per shot), each with a timeout; a shot that fails or hangs is reported and
the others complete. Exit codes: 0 every shot done, 1 a shot failed, 2 bad arguments or a bad script.
"""

from __future__ import annotations

import argparse
import math
import json
import os
import sys
from pathlib import Path

from ..aesthetic_edits import script

COMMAND = "aesthetic_edits"  # blender -c aesthetic_edits
DEFAULT_TIMEOUT = 1800.0


def _parser(prog: str) -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog=prog, description="Aesthetic edits on many shots: run an edit script "
                                     "(TOML or JSON) on .blend files, headless.")
    sub = parser.add_subparsers(dest="command", required=True, metavar="{apply,shot,check}")
    apply = sub.add_parser("apply", help="run an edit script on shots, one process per shot")
    shot = sub.add_parser("shot", help="run an edit script on one shot in this process")
    check = sub.add_parser("check", help="check an edit script and say what it does")
    for p in (apply, shot, check):
        p.add_argument("--script", required=True, help="the edit script (.toml or .json)")
    for p in (apply, shot):
        where = p.add_mutually_exclusive_group()
        where.add_argument("--output", help="output folder (apply) or file (shot); the shots are left as they are")
        where.add_argument("--in-place", action="store_true", help="overwrite each shot with its edited version")
        p.add_argument("--dry-run", action="store_true", help="check the script against every shot and report what "
                       "would change, writing no .blend")
        p.add_argument("--again", action="store_true", help="apply the script even to an action that already has "
                       "its edits (a file this same script made), which applies them twice")
    apply.add_argument("shots", nargs="+", metavar="SHOT.blend")
    apply.add_argument("--jobs", type=int, default=0, help="shots at once (default: the cores)")
    apply.add_argument("--timeout", type=float, default=DEFAULT_TIMEOUT, help="seconds a shot may take (default "
                       f"{DEFAULT_TIMEOUT:g}, 0 no limit); a shot past it is stopped and reported")
    apply.add_argument("--dask", metavar="SCHEDULER_ADDRESS", help="run the shots on a Dask cluster")
    apply.add_argument("--report-dir", help="where the reports go (default OUTPUT/reports, or "
                       "./aesthetic-edits-reports with --in-place or --dry-run)")
    shot.add_argument("shot", metavar="SHOT.blend")
    shot.add_argument("--report", required=True, help="the shot's JSON report")
    shot.add_argument("--timeout", type=float, default=0.0, help="seconds after which this process ends itself, "
                      "even stuck in Blender's C code (exit code 1, where it hung on stderr); 0: no limit. For farms "
                      "that have no time limit of their own (apply's pool has its own)")
    return parser


def main(argv: list[str] | None = None, prog: str = "aesthetic-edits") -> int:
    """Run the command; returns the exit code (Blender's -c handler and the console entry point use it)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    try:
        args = _parser(prog).parse_args(argv)
    except SystemExit as stop:  # argparse's own exit: help (0) or a usage error (2), already printed
        return int(stop.code or 0)
    return {"apply": _apply, "shot": _shot, "check": _check}[args.command](args)


def _read(path: str):
    from ..operators import scripts  # bpy: imported when a command runs

    return scripts.read(path)


def _check(args) -> int:
    try:
        loaded = _read(args.script)
    except script.ScriptError as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    print(f"{Path(args.script).name}: a valid edit script with {len(loaded.entries)} edit(s)"
          + (" and the simulate pass" if loaded.simulate is not None else ""))
    for i, e in enumerate(loaded.entries, 1):
        extra = {k: v for k, v in e.as_dict().items() if k != "type"}
        print(f"  {i}. {e.edit}: {', '.join(f'{k}={v!r}' for k, v in extra.items()) or 'defaults'}")
    return 0


def _write_json(path: Path, data: dict) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    temporary = path.with_name(path.name + ".tmp")
    temporary.write_text(json.dumps(data, indent=2, ensure_ascii=False), encoding="utf-8")
    os.replace(temporary, path)


def _shot(args) -> int:
    from .shot import extension_version, run_shot

    report_path = Path(args.report)
    if report_path.is_file():  # an earlier run's report must never pass for this one's (a timeout writes none)
        report_path.unlink()
    if args.timeout < 0 or args.timeout != args.timeout:
        print("error: --timeout must be 0 (no limit) or more seconds", file=sys.stderr)
        return 2
    if args.timeout:
        import faulthandler

        faulthandler.dump_traceback_later(args.timeout, exit=True)  # a C thread: it fires whatever Python does
    try:
        loaded = _read(args.script)
    except script.ScriptError as error:
        _write_json(report_path, {"shot": str(Path(args.shot).resolve()), "output": None, "ok": False,
                                  "seconds": 0.0, "extension_version": extension_version(), "edits": [],
                                  "bones_changed": 0, "keys_changed": 0, "warnings": [], "errors": [str(error)]})
        print(f"error: {error}", file=sys.stderr)
        return 2
    report = run_shot(args.shot, loaded, args.output, args.in_place, args.dry_run, args.again)
    _write_json(report_path, report)
    state = "ok" if report["ok"] else "FAILED: " + "; ".join(report["errors"])
    print(f"{Path(args.shot).name}: {state} ({report['keys_changed']} keys on {report['bones_changed']} bones, "
          f"{report['seconds']:.1f} s)")
    return 0 if report["ok"] else 1


# A shot process in the bpy module ends itself once its report is written: the module's teardown can hang (4.5).
_BOOT = ("import importlib, os, sys, bpy, addon_utils\n"
         "if addon_utils.enable({0!r}, default_set=False, handle_error=lambda e: None) is None:\n"
         "    print('error: the Aesthetic Edits extension ({0}) is not installed for this Python\\'s bpy (its user "
         "extensions: BLENDER_USER_RESOURCES=' + os.environ.get('BLENDER_USER_RESOURCES', '(not set)') + '); a farm "
         "worker needs it installed as the machine that started the batch has it', file=sys.stderr)\n"
         "    code = 2\n"
         "else:\n"
         "    code = importlib.import_module({0!r} + '.batch.cli').main(sys.argv[1:])\n"
         "sys.stdout.flush(); sys.stderr.flush(); os._exit(code)\n")


def worker_command() -> list[str]:
    """How a shot process is started: Blender's own binary with our command; in the bpy module (no binary), this
    Python, enabling this same installed extension (whichever repository holds it) and running its command."""
    import bpy

    if bpy.app.binary_path:  # empty in the bpy module
        return [bpy.app.binary_path, "--background", "--disable-autoexec", "-c", COMMAND]
    return [sys.executable, "-c", _BOOT.format(__package__.rsplit(".", 1)[0])]


def plan(shots: list[str], output: str | None, in_place: bool, report_dir: str | None, dry_run: bool
         ) -> tuple[list[tuple[Path, Path | None, Path]], Path]:
    """(shot, output file, report file) per shot, and the reports' folder; ValueError for a plan that would lose
    work. Outputs keep the shots' folders below the folder they share (as listed: a symbolic link keeps its own
    name and folder), so two shots with one file name stay apart. Refused: a shot given twice (or two links to one
    file), an output that would land on any listed shot, an --output or --report-dir that is a file."""
    paths = [Path(os.path.abspath(s)) for s in shots]
    real: dict[Path, Path] = {}
    for p in paths:
        other = real.setdefault(p.resolve(), p)
        if other is not p:
            raise ValueError(f"{p} is given twice" if other == p else f"{other} and {p} are one file, given twice")
    root = Path(os.path.abspath(output)) if output else None
    reports = Path(os.path.abspath(report_dir)) if report_dir else (
        root / "reports" if root is not None and not dry_run else Path(os.path.abspath("aesthetic-edits-reports")))
    for flag, folder in (("--output", root), ("--report-dir", reports)):
        if folder is not None and folder.exists() and not folder.is_dir():
            raise ValueError(f"{flag} {folder} is a file: give a folder")
    common = Path(os.path.commonpath([str(p.parent) for p in paths]))
    out = []
    for p in paths:
        rel = p.relative_to(common)
        target = p if in_place else (root / rel if root is not None else None)
        if target is not None and not in_place and target.resolve() in real:
            raise ValueError(f"the output {target} would overwrite the shot {real[target.resolve()]}: choose an "
                             "--output folder that holds no shot (or --in-place to overwrite each shot with its own "
                             "edit)")
        out.append((p, target, reports / rel.with_suffix(".report.json")))  # as the Flamenco tasks name them
    return out, reports


def _apply(args) -> int:
    from . import pool
    from .progress import Progress

    try:
        _read(args.script)  # before any shot is opened
    except script.ScriptError as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    if not (args.output or args.in_place or args.dry_run):
        print("error: give --output OUT_DIR, --in-place, or --dry-run", file=sys.stderr)
        return 2
    try:
        planned, report_dir = plan(args.shots, args.output, args.in_place, args.report_dir, args.dry_run)
    except ValueError as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    base = worker_command() + ["shot", "--script", str(Path(args.script).resolve())]
    jobs = []
    for shot, target, report in planned:
        argv = base + ["--report", str(report)]
        if args.in_place:
            argv.append("--in-place")
        elif target is not None:
            argv += ["--output", str(target)]
        if args.dry_run:
            argv.append("--dry-run")
        if args.again:
            argv.append("--again")
        jobs.append(pool.ShotJob(str(shot), argv + [str(shot)], str(report), args.timeout or math.inf))
    if not (args.timeout >= 0):
        print("error: --timeout must be 0 (no limit) or more seconds", file=sys.stderr)
        return 2
    progress = Progress(len(jobs))
    cancelled = False
    stop_signals = _stop_on_signals()
    try:
        if args.dask:
            from . import farm_dask

            reports = farm_dask.run_dask(jobs, args.dask, progress=progress)
        else:
            reports = pool.run_local(jobs, workers=args.jobs or None, progress=progress)
    except pool.BatchCancelled as stop:
        reports, cancelled = stop.reports, True
    except (ValueError, RuntimeError, OSError) as error:  # a bad --jobs, an unreachable scheduler
        print(f"error: {error}", file=sys.stderr)
        return 2
    finally:
        progress.close()
        _restore_signals(stop_signals)
    code = summarise(reports, [r for _, _, r in planned], report_dir, args)
    return 130 if cancelled else code


def _stop_on_signals() -> dict:
    """SIGTERM and SIGHUP (a queue manager's kill, a closed terminal) stop the batch as Ctrl-C does: the running
    shots are ended and the reports written. Only from the main thread (where Blender runs commands)."""
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread():
        return {}

    def interrupt(signum, _frame):
        raise KeyboardInterrupt(f"signal {signum}")

    kept = {}
    for name in ("SIGTERM", "SIGHUP"):
        if hasattr(signal, name):
            kept[name] = signal.signal(getattr(signal, name), interrupt)
    return kept


def _restore_signals(kept: dict) -> None:
    import signal

    for name, handler in kept.items():
        signal.signal(getattr(signal, name), handler)


def summarise(reports: list[dict], paths: list[Path], report_dir: Path, args) -> int:
    """Write summary.json (and, for a shot that wrote no report of its own, the pool's, so every shot has its
    file), print a line per shot and the totals; the exit code."""
    from .shot import extension_version

    for report, path in zip(reports, paths):
        for key, value in (("script", Path(args.script).name), ("dry_run", args.dry_run),
                           ("extension_version", extension_version())):
            report.setdefault(key, value)
        if not path.exists():
            _write_json(path, report)
    failed = [r for r in reports if not r.get("ok")]
    summary = {"script": str(Path(args.script).resolve()), "dry_run": args.dry_run, "ok": not failed,
               "shots": len(reports), "succeeded": len(reports) - len(failed), "failed": len(failed),
               "keys_changed": sum(r.get("keys_changed", 0) for r in reports if r.get("ok")),
               "seconds": round(sum(r.get("seconds", 0.0) for r in reports), 3), "reports": reports}
    _write_json(report_dir / "summary.json", summary)
    for r in reports:
        state = "ok" if r.get("ok") else "FAILED: " + "; ".join(r.get("errors", []))
        print(f"  {Path(r['shot']).name}: {state}" + (f" ({len(r['warnings'])} warning(s))" if r.get("warnings")
                                                      else ""))
    print(f"{summary['succeeded']} of {summary['shots']} shot(s) done, {summary['failed']} failed"
          f"{' (dry run: nothing written)' if args.dry_run else ''}; reports in {report_dir}")
    return 1 if failed else 0
