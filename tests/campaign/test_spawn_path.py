"""Spawned campaign workers do not inherit unzipped FMUs' resources folders on sys.path.

pythonfmu prepends an instance's ``resources`` folder to ``sys.path``; a ``spawn`` worker
started afterwards imported ``fmu_src``/``native`` from that FMU's copy and fell back to the
Python maths (~25x slower plans, silently). What a spawned child gets is
``multiprocessing.spawn.get_preparation_data``'s ``sys_path``, read at ``Process.start``:
that is what is checked, with no process started.
"""

from __future__ import annotations

import sys
from multiprocessing import spawn
from pathlib import Path

from rigs.campaign.pool import spawn_path


def test_workers_start_without_fmu_resources_on_their_path(tmp_path, monkeypatch):
    fmu = tmp_path / "unzipped_fmu"
    (fmu / "resources").mkdir(parents=True)
    (fmu / "modelDescription.xml").write_text("<fmiModelDescription/>")
    other = tmp_path / "project" / "resources"   # a folder named so, not an FMU's: kept
    other.mkdir(parents=True)
    path = [str(fmu / "resources"), str(other), *sys.path]
    monkeypatch.setattr(sys, "path", path)
    with spawn_path():
        child = spawn.get_preparation_data("worker")["sys_path"]
    # the caller's path in its order, less every unzipped FMU's resources folder (this
    # one and those earlier tests' FMUs left), the other "resources" folder kept
    def an_fmus(p):
        return Path(p).name == "resources" and (Path(p).parent / "modelDescription.xml").exists()

    assert child == [p for p in path if not an_fmus(p)]
    assert str(fmu / "resources") not in child and str(other) in child
    # the caller's own list comes back, the FMU's folder still first (its instance needs it)
    assert sys.path is path and sys.path[0] == str(fmu / "resources")
