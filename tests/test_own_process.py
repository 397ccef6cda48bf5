"""hil.base.own_process: a child the gateway starts runs the caller's code, whatever directory it is
started from (python -m alone would import a `hil` found in the working directory first)."""
from __future__ import annotations

import subprocess

from hil import __version__
from hil.base.own_process import PACKAGE_ROOT, module_command


def test_a_child_started_beside_a_decoy_package_runs_this_one(tmp_path):
    decoy = tmp_path / "hil"
    decoy.mkdir()
    (decoy / "__init__.py").write_text("raise SystemExit('the decoy hil package was imported')\n")
    (decoy / "cli").mkdir()
    command, env = module_command("hil.cli", "--version")
    done = subprocess.run(command, cwd=tmp_path, env=env, capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    assert __version__ in done.stdout
    # and without -P the same start imports the decoy: what the module guards against
    plain = subprocess.run([c for c in command if c != "-P"], cwd=tmp_path, env=env,
                           capture_output=True, text=True, timeout=60)
    assert "decoy" in plain.stderr


def test_the_package_root_comes_first_on_the_childs_path(monkeypatch):
    monkeypatch.setenv("PYTHONPATH", "/somewhere/else")
    command, env = module_command("hil.log.logprocess", "a", "b")
    assert command[1:] == ["-P", "-m", "hil.log.logprocess", "a", "b"]
    assert env["PYTHONPATH"].split(":") == [PACKAGE_ROOT, "/somewhere/else"]
