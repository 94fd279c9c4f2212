"""The compiled kernels (pairgrasp/kernels.py): built ahead of time on first use, saying so; the
same grasps as numba's JIT; a wrong array refused before it reaches compiled code; numba's JIT,
after a warning, where they cannot be built."""
import importlib.machinery
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from pairgrasp import kernels

FIXTURES = Path(__file__).parent / "fixtures"
CAMERA = str(FIXTURES / "frame_camera.json")
# a one-shot plan of the fixture frame; prints whether numba was imported
PLAN = """import sys
from pairgrasp.app.cli import main
code = main(["plan", sys.argv[1], "--intrinsics", sys.argv[2], "--extrinsic", sys.argv[2],
             "--quiet", "--json", sys.argv[3]])
print("numba imported:", "numba" in sys.modules)
sys.exit(code)
"""


def _plan(out: Path, **env) -> subprocess.CompletedProcess:
    run = subprocess.run([sys.executable, "-c", PLAN, str(FIXTURES / "frame.png"), CAMERA, str(out)],
                         capture_output=True, text=True, env={**os.environ, **env}, timeout=900)
    assert run.returncode == 0, run.stderr
    return run


def _grasps(path: Path):
    doc = json.loads(path.read_text())
    return doc["grasps"], doc["objects"]


def test_built_on_first_use_saying_so_and_the_same_grasps_as_numbas_jit(tmp_path):
    where = tmp_path / "kernels"
    env = {"PAIRGRASP_KERNEL_DIR": str(where), "PAIRGRASP_KERNELS": "aot"}
    first = _plan(tmp_path / "first.json", **env)
    assert "compiling kernels (first run only" in first.stderr
    built = list(where.glob("kernels_*" + importlib.machinery.EXTENSION_SUFFIXES[0]))
    assert len(built) == 1
    again = _plan(tmp_path / "again.json", **env)
    assert "compiling" not in again.stderr and "numba imported: False" in again.stdout
    jit = _plan(tmp_path / "jit.json", PAIRGRASP_KERNELS="jit")
    assert "numba imported: True" in jit.stdout
    grasps, objects = _grasps(tmp_path / "again.json")
    assert len(grasps) > 0
    assert (grasps, objects) == _grasps(tmp_path / "first.json") == _grasps(tmp_path / "jit.json")


def test_without_a_c_compiler_numba_runs_them_after_a_warning(tmp_path):
    where = tmp_path / "kernels"
    run = _plan(tmp_path / "plan.json", PAIRGRASP_KERNEL_DIR=str(where), PAIRGRASP_KERNELS="aot",
                CC="/nonexistent/cc")
    assert "could not be compiled ahead of time (no C compiler: '/nonexistent/cc' not found)" \
        in run.stderr
    assert "numba imported: True" in run.stdout
    assert len(_grasps(tmp_path / "plan.json")[0]) > 0
    again = _plan(tmp_path / "again.json", PAIRGRASP_KERNEL_DIR=str(where), PAIRGRASP_KERNELS="aot",
                  CC="/nonexistent/cc")
    assert "warning" not in again.stderr        # said once; the failure is remembered


def test_a_wrong_array_is_refused_before_it_reaches_compiled_code():
    if kernels.library() is None:
        pytest.skip("no compiled kernels on this machine (numba's JIT checks its own types)")
    from pairgrasp.method import pairs

    p = np.array([[0.0, 0, 0], [0.01, 0, 0], [0.5, 0, 0]])
    blocks = np.array([[0, 3, 0, 3, 1]], dtype=np.int64)
    assert pairs._count_block_pairs(p, blocks, 0.02 ** 2, 0.0).tolist() == [1]
    with pytest.raises(TypeError, match="_count_block_pairs: argument 0 must be a writeable "
                                        r"float64\[:, ::1\] array, got float32"):
        pairs._count_block_pairs(p.astype(np.float32), blocks, 0.02 ** 2, 0.0)
    with pytest.raises(TypeError, match="argument 0 .* C order False"):
        pairs._count_block_pairs(np.asfortranarray(p), blocks, 0.02 ** 2, 0.0)
    with pytest.raises(TypeError, match="argument 1 .* got list"):
        pairs._count_block_pairs(p, blocks.tolist(), 0.02 ** 2, 0.0)


def test_the_librarys_name_follows_the_kernels_code_and_signature():
    assert kernels.key() == kernels.key()
    k = next(k for k in kernels._KERNELS if k.__name__ == "_count_block_pairs")
    before = kernels.key()
    old = k.args
    try:
        k.args = old[:-1] + ("float32",)
        assert kernels.key() != before
    finally:
        k.args = old
    assert kernels.key() == before
    func = k.py_func

    def edited(p, blocks, r2, min2):          # the same signature, another body
        return np.zeros(blocks.shape[0], dtype=np.int64) + 1

    try:
        k.py_func = edited
        assert kernels.key() != before
    finally:
        k.py_func = func
    assert kernels.key() == before
