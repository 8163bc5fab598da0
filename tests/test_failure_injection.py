"""A write that fails midway leaves the previous file or folder whole, and no debris.

Every writer of the project is interrupted at several points (an exception raised from
inside the write, as a full disk or a kill between two steps would): the target must
read back exactly as before, and no temporary file or folder may be left beside it.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from fosplan.core import Trajectory
from fosplan.core import io as core_io
from fosplan.data import dataset as dataset_mod
from fosplan.data import read_dataset, write_dataset
from fosplan.data.artifact import read_artifact, write_artifact
from fosplan.planning import min_jerk_move
from fosplan.robot import Robot
from fosplan.testbed import VirtualCell, table_one
from fosplan.testbed.files import read_pickup, write_pickup

ROBOT = Robot()
Q0 = np.deg2rad([0, 30, 0, -90, 0, 60, 0])


def _recording(eid: str, *, seed: int = 0):
    """A short testbed recording named ``eid``."""
    import dataclasses

    cell = VirtualCell(ROBOT)
    pick = cell.pickup(table_one()["P12"], np.random.default_rng(seed))
    traj = min_jerk_move(Q0, Q0 + np.deg2rad([20, 5, 0, 10, 0, -5, 30]), ROBOT.limits,
                         scale=0.5)
    rec = cell.run(pick, traj, np.random.default_rng(seed)).recording
    return dataclasses.replace(rec, experiment_id=eid)


class Boom(RuntimeError):
    pass


def _fail_on_call(n: int, real):
    """A stand-in for ``real`` that raises on its ``n``-th call (1-based)."""
    calls = {"n": 0}

    def wrapper(*args, **kwargs):
        calls["n"] += 1
        if calls["n"] == n:
            raise Boom(f"injected failure at call {n}")
        return real(*args, **kwargs)

    return wrapper


def _debris(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if p.name.startswith("."))


# ------------------------------------------------------------------ dataset folder


@pytest.mark.parametrize("call", [1, 2, 4])
def test_a_failed_dataset_write_keeps_the_old_dataset(tmp_path: Path,
                                                      monkeypatch: pytest.MonkeyPatch,
                                                      call: int) -> None:
    out = tmp_path / "ds"
    write_dataset(out, [_recording("old-a"), _recording("old-b", seed=1)])
    monkeypatch.setattr(dataset_mod.pq, "write_table",
                        _fail_on_call(call, dataset_mod.pq.write_table))
    with pytest.raises(Boom):
        write_dataset(out, [_recording("new", seed=2)], overwrite=True)
    ids = sorted(r.experiment_id for r in read_dataset(out).recordings())
    assert ids == ["old-a", "old-b"]
    assert _debris(tmp_path) == []


def test_a_failed_swap_puts_the_old_dataset_back(tmp_path: Path,
                                                 monkeypatch: pytest.MonkeyPatch) -> None:
    out = tmp_path / "ds"
    write_dataset(out, [_recording("old-a")])
    real = Path.rename
    calls = {"n": 0}

    def rename(self: Path, target):
        calls["n"] += 1
        if calls["n"] == 2:  # the old folder is aside, the new one not yet in place
            raise Boom("killed between the two renames")
        return real(self, target)

    monkeypatch.setattr(Path, "rename", rename)
    with pytest.raises(Boom):
        write_dataset(out, [_recording("new", seed=2)], overwrite=True)
    monkeypatch.setattr(Path, "rename", real)
    assert [r.experiment_id for r in read_dataset(out).recordings()] == ["old-a"]
    assert _debris(tmp_path) == []


# ------------------------------------------------------------------ model artifact


@pytest.mark.parametrize("step", ["fsync", "swap"])
def test_a_failed_artifact_write_keeps_the_old_artifact(tmp_path: Path,
                                                        monkeypatch: pytest.MonkeyPatch,
                                                        step: str) -> None:
    out = tmp_path / "model"
    old = {"w": np.arange(5.0)}
    write_artifact(out, "fos-model", {"a": 1}, old)
    if step == "fsync":  # the second file of the new folder fails to reach the disk
        import os

        monkeypatch.setattr(os, "fsync", _fail_on_call(2, os.fsync))
    else:
        monkeypatch.setattr(Path, "rename", _fail_on_call(2, Path.rename))
    with pytest.raises(Boom):
        write_artifact(out, "fos-model", {"a": 2}, {"w": np.ones(3)}, overwrite=True)
    monkeypatch.undo()
    params, arrays = read_artifact(out, "fos-model")
    assert params == {"a": 1}
    np.testing.assert_array_equal(arrays["w"], old["w"])
    assert _debris(tmp_path) == []


# ------------------------------------------------------------------ single files


@pytest.mark.parametrize("suffix", [".csv", ".json"])
def test_a_failed_trajectory_write_keeps_the_old_file(tmp_path: Path,
                                                      monkeypatch: pytest.MonkeyPatch,
                                                      suffix: str) -> None:
    t = np.linspace(0.0, 1.0, 6)
    q = np.outer(t, np.ones(7))
    old = Trajectory(t, q, np.ones_like(q), np.zeros_like(q))
    target = tmp_path / f"traj{suffix}"
    old.write(target)
    before = target.read_bytes()
    # the stream fails after part of the new content was written
    monkeypatch.setattr(core_io.os, "fsync", _fail_on_call(1, core_io.os.fsync))
    new = Trajectory(t, 2 * q, 2 * np.ones_like(q), np.zeros_like(q))
    with pytest.raises(Boom):
        new.write(target)
    assert target.read_bytes() == before
    assert _debris(tmp_path) == []


# ------------------------------------------------------------------ pickup folder


def test_a_failed_pickup_write_keeps_the_old_folder(tmp_path: Path,
                                                    monkeypatch: pytest.MonkeyPatch) -> None:
    cell, spec = VirtualCell(), table_one()["P12"]
    out = tmp_path / "pickup"
    write_pickup(out, cell.pickup(spec, np.random.default_rng(1)), seed=1)
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    real_dumps = json.dumps
    monkeypatch.setattr(json, "dumps", _fail_on_call(2, real_dumps))  # the instance file
    with pytest.raises(Boom):
        write_pickup(out, cell.pickup(spec, np.random.default_rng(2)), seed=2)
    monkeypatch.undo()
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    read_pickup(out)
    assert _debris(tmp_path) == []


@pytest.mark.parametrize("call", [1, 2])
def test_a_failed_pickup_swap_keeps_the_old_folder(tmp_path: Path,
                                                   monkeypatch: pytest.MonkeyPatch,
                                                   call: int) -> None:
    cell, spec = VirtualCell(), table_one()["P12"]
    out = tmp_path / "pickup"
    write_pickup(out, cell.pickup(spec, np.random.default_rng(1)), seed=1)
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    # call 1 moves the old folder aside, call 2 renames the new one in
    monkeypatch.setattr(Path, "rename", _fail_on_call(call, Path.rename))
    with pytest.raises(Boom):
        write_pickup(out, cell.pickup(spec, np.random.default_rng(2)), seed=2)
    monkeypatch.undo()
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    assert read_pickup(out).mass_estimate_kg > 0
    assert _debris(tmp_path) == []
