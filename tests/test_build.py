"""The build of the compiled core (CMakeLists.txt) on a machine without a C++ compiler.

CMake's configure step is run as scikit-build-core runs it at install, with no compiler
to find: it must stop with a message that names what is missing and both ways on, and
with ``COOPCTL_CORE=OFF`` it must configure without one (and leave the mark that tells
coopctl the core was left out on purpose).  The project's CMake (``cmake`` on PATH, as
on the project's machines) runs it; the full build is CI's install.
"""

from __future__ import annotations

import os
import shutil
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
CMAKE = shutil.which("cmake")
pytestmark = pytest.mark.skipif(CMAKE is None, reason="no cmake on PATH to configure with")


def _configure(tmp_path: Path, env: dict[str, str], *args: str
               ) -> subprocess.CompletedProcess[str]:
    assert CMAKE is not None
    return subprocess.run([CMAKE, "-S", str(ROOT), "-B", str(tmp_path / "b"), *args],
                          env=env, capture_output=True, text=True, timeout=120)


@pytest.mark.parametrize("how", ["CXX names no compiler", "no compiler on PATH"])
def test_without_a_compiler_the_install_names_what_is_missing(tmp_path: Path,
                                                              how: str) -> None:
    env = {"HOME": os.environ.get("HOME", "/tmp")}
    if how == "CXX names no compiler":
        env |= {"PATH": os.environ["PATH"], "CXX": "/nonexistent/c++"}
    else:
        # A PATH with the build tool (as scikit-build-core brings one) but no c++, g++,
        # clang++ or other compiler.
        tools = tmp_path / "bin"
        tools.mkdir()
        make = shutil.which("make")
        if make is None:
            pytest.skip("no make on PATH")
        (tools / "make").symlink_to(make)
        env |= {"PATH": str(tools)}
    out = _configure(tmp_path, env)
    text = " ".join((out.stdout + out.stderr).split())
    assert out.returncode != 0, text
    assert "coopctl: no C++ compiler found" in text
    assert "apt install g++" in text
    assert "-C cmake.define.COOPCTL_CORE=OFF" in text


def test_core_off_configures_without_a_compiler(tmp_path: Path) -> None:
    env = {"HOME": os.environ.get("HOME", "/tmp"), "PATH": os.environ["PATH"],
           "CXX": "/nonexistent/c++"}
    out = _configure(tmp_path, env, "-DCOOPCTL_CORE=OFF")
    assert out.returncode == 0, out.stdout + out.stderr
    assert "COOPCTL_CORE=OFF: the compiled core is not built" in out.stdout
    assert (tmp_path / "b" / "_core_disabled.py").exists()
    # Not kept: the next configure of the same folder asks for the core again.
    cache = (tmp_path / "b" / "CMakeCache.txt").read_text()
    assert "COOPCTL_CORE:" not in cache
