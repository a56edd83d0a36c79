"""Checkpoints a training run resumes from exactly: each one a folder written whole or not at all.

A checkpoint is ``checkpoints/step_<steps>/`` holding the model
(``model.zip``), its observation statistics (``model.vecnormalize.npz``, when
the run normalises) and ``state.json`` (the evaluation, progress and
curriculum histories up to that step), plus ``manifest.json``, which names
every file with its size and SHA-256. The files are written into a hidden
temporary folder, the manifest last, and the folder is renamed into place:
a run killed while writing leaves no ``step_*`` folder, and a ``step_*``
folder whose files do not match their manifest (a truncated copy, a file
deleted) is not complete. Resume takes the newest complete one.

Checkpoints are taken between a rollout and the next one (after the
algorithm's update), never in the middle of a rollout, so that a run resumed
from one collects and updates exactly as the uninterrupted run would have
from there.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import shutil
import sys
from collections.abc import Callable
from pathlib import Path

from stable_baselines3.common.callbacks import BaseCallback

from perch_gym.util.atomic_files import (
    current_umask,
    remove_abandoned_staging,
    staging_folder,
    write_bytes_atomic,
)

FOLDER = "checkpoints"
MANIFEST = "manifest.json"
STAGING = ".staging-"  # a checkpoint being written: checkpoints/.staging-<pid>-<random>/
_NAME = re.compile(r"step_(\d+)")


def _digest(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def _fsync_folder(folder: Path) -> None:
    fd = os.open(folder, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def write_checkpoint(out: Path, steps: int, files: dict[str, bytes]) -> Path:
    """Write ``files`` (name -> content) as the checkpoint of ``steps``, atomically; return its folder."""
    root = Path(out) / FOLDER
    root.mkdir(parents=True, exist_ok=True)
    final = root / f"step_{int(steps)}"
    remove_abandoned_staging(root, STAGING)  # a checkpoint a killed run was writing
    tmp = staging_folder(root, STAGING)
    try:
        manifest = {"steps": int(steps), "files": {}}
        for name, content in files.items():
            write_bytes_atomic(tmp / name, content)
            manifest["files"][name] = {"bytes": len(content), "sha256": _digest(content)}
        write_bytes_atomic(tmp / MANIFEST, json.dumps(manifest, indent=2).encode())
        os.chmod(tmp, 0o777 & ~current_umask())
        if final.exists():  # the same step written again (a resumed run's end): replace it
            shutil.rmtree(final)
        os.rename(tmp, final)
        _fsync_folder(root)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return final


def problem(folder: Path) -> str | None:
    """Why the checkpoint in ``folder`` is not complete, or None if every file matches its manifest."""
    try:
        manifest = json.loads((folder / MANIFEST).read_text())
        files = manifest["files"]
    except (OSError, ValueError, KeyError, TypeError) as error:
        return f"no readable {MANIFEST} ({type(error).__name__})"
    for name, expected in files.items():
        try:
            content = (folder / name).read_bytes()
        except OSError:
            return f"{name} is missing"
        if len(content) != expected["bytes"] or _digest(content) != expected["sha256"]:
            return f"{name} is not the file that was written ({len(content)} of {expected['bytes']} bytes)"
    return None


def checkpoints(out: Path) -> list[tuple[int, Path]]:
    """Every ``step_*`` folder of the run, newest first (complete or not)."""
    found = []
    for path in (Path(out) / FOLDER).glob("step_*"):
        match = _NAME.fullmatch(path.name)
        if match and path.is_dir():
            found.append((int(match.group(1)), path))
    return sorted(found, reverse=True)


def latest_checkpoint(out: Path, report: Callable[[str], None] | None = None) -> Path | None:
    """The newest complete checkpoint of the run in ``out`` (None if there is none).

    Each newer one that is not complete is reported (default: to stderr) and skipped.
    """
    report = report or (lambda text: print(text, file=sys.stderr))
    for _, folder in checkpoints(out):
        why = problem(folder)
        if why is None:
            return folder
        report(f"checkpoint {folder} is incomplete ({why}); trying the one before it")
    return None


def legacy_checkpoints(out: Path) -> list[Path]:
    """SB3 CheckpointCallback files of runs made before these checkpoints (``model_<n>_steps.zip``)."""
    return sorted((Path(out) / FOLDER).glob("model_*_steps.zip"))


class CheckpointBetweenRollouts(BaseCallback):
    """Write a checkpoint at the first rollout start at or after every ``every`` env steps, and at the end.

    ``contents()`` gives the files of a checkpoint (name -> bytes) at the
    moment it is called; the callback only decides when and writes them.
    """

    def __init__(self, out: Path, every: int, contents: Callable[[], dict[str, bytes]]) -> None:
        super().__init__()
        self.out, self.every, self.contents = Path(out), max(1, int(every)), contents
        self.written_at = -1

    def _on_training_start(self) -> None:
        self.written_at = self.num_timesteps  # a resumed run starts from a checkpoint of this step
        self.next_at = (self.num_timesteps // self.every + 1) * self.every

    def _write(self) -> None:
        write_checkpoint(self.out, self.num_timesteps, self.contents())
        self.written_at = self.num_timesteps
        self.next_at = (self.num_timesteps // self.every + 1) * self.every

    def _on_rollout_start(self) -> None:
        self.num_timesteps = self.model.num_timesteps
        if self.num_timesteps >= self.next_at:
            self._write()

    def _on_training_end(self) -> None:
        self.num_timesteps = self.model.num_timesteps
        if self.num_timesteps > self.written_at:
            self._write()

    def _on_step(self) -> bool:
        return True


__all__ = [
    "CheckpointBetweenRollouts",
    "checkpoints",
    "latest_checkpoint",
    "legacy_checkpoints",
    "problem",
    "write_checkpoint",
]
