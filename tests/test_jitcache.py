"""numba's cache: a per-user folder outside the sources, and a first-run notice."""

from __future__ import annotations

import io
import os
import subprocess
import sys
from pathlib import Path

import learig
from learig import jitcache

SRC = Path(learig.__file__).parent


def _env(**extra: str) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
    env.update(extra)
    return env


def test_the_cache_goes_to_a_per_user_folder_not_beside_the_sources(tmp_path):
    """A cold process compiles a function: its cache files land under
    $XDG_CACHE_HOME/learig/numba, and nothing is written into the package."""
    before = {p for p in SRC.rglob("*.nbi")}
    code = ("import os, learig\nfrom learig import numerics\nnumerics.sin(1.0)\n"
            "print(os.environ['NUMBA_CACHE_DIR'])")
    out = subprocess.run([sys.executable, "-c", code], env=_env(XDG_CACHE_HOME=str(tmp_path)),
                         capture_output=True, text=True, timeout=300, check=True).stdout
    cache = Path(out.strip())
    assert cache == tmp_path / "learig" / "numba"
    assert any("numerics.sin" in p.name for p in cache.rglob("*.nbi"))
    assert {p for p in SRC.rglob("*.nbi")} <= before


def test_numba_cache_dir_set_by_the_user_wins(tmp_path):
    code = "import os, learig; print(os.environ['NUMBA_CACHE_DIR'])"
    out = subprocess.run([sys.executable, "-c", code],
                         env=_env(NUMBA_CACHE_DIR=str(tmp_path / "mine")),
                         capture_output=True, text=True, timeout=120, check=True).stdout
    assert out.strip() == str(tmp_path / "mine")


def test_a_first_run_says_it_compiles_and_a_later_one_does_not(tmp_path, monkeypatch):
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path))
    err = io.StringIO()
    assert jitcache.notice_if_cold(err)
    line = err.getvalue()
    assert line.count("\n") == 1 and "compiling" in line and jitcache.COLD_START_HINT in line
    assert str(tmp_path) in line
    jitcache.mark_warm()
    again = io.StringIO()
    assert not jitcache.notice_if_cold(again) and again.getvalue() == ""
    # another cache folder (say, the CPU variant's) is cold again
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path / "other"))
    assert jitcache.notice_if_cold(io.StringIO())
