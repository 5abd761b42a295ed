# SPDX-License-Identifier: GPL-3.0-or-later
"""Batch edits for pipelines: the `blender -c aesthetic_edits` command (registered here), the console entry point
`aesthetic-edits` (batch/launcher, for the bpy module) and the Python API both use.

The Python API, for `blender --background shot.blend --python my_script.py` (import it from the installed
extension, `bl_ext.user_default.aesthetic_edits.batch`):
- `read_script(path)`: an edit script file, checked (raises `ScriptError`);
- `apply_script(edit_script, dry_run=False, again=False)`: run it on the open file's rigs (and record it there);
  returns the report's body;
- `run_shot(shot, edit_script, output=None, in_place=False, dry_run=False, again=False)`: open, edit, save
  atomically, report (the edited shot stays open; `bpy.data.filepath` is still the shot's: don't save over it);
- `main(argv)`: the command itself (`main(["apply", "--script", "style.toml", "--output", "out", "a.blend"])`).
The pool and Dask parts (`pool`, `farm_dask`) need no Blender: each shot is its own process.
"""

_handle = None


def read_script(path):
    from ..operators import scripts

    return scripts.read(path)


def apply_script(edit_script, dry_run: bool = False, again: bool = False) -> dict:
    from .shot import apply_script as apply

    return apply(edit_script, dry_run, again)


def run_shot(shot, edit_script, output=None, in_place: bool = False, dry_run: bool = False,
             again: bool = False) -> dict:
    from .shot import run_shot as run

    return run(shot, edit_script, output, in_place, dry_run, again)


def main(argv=None) -> int:
    from .cli import main as run

    return run(argv)


def _command(argv) -> int:
    from .cli import main as run

    return run(argv, prog="blender -c aesthetic_edits")


def register() -> None:
    """The command line command `blender -c aesthetic_edits` (Blender 4.2 and later)."""
    global _handle
    import bpy

    from .cli import COMMAND

    _handle = bpy.utils.register_cli_command(COMMAND, _command)


def unregister() -> None:
    global _handle
    import bpy

    if _handle is not None:
        bpy.utils.unregister_cli_command(_handle)
        _handle = None
