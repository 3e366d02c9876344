"""Thread limits and MKL reproducibility are applied at run time, never on import.

The architecture issue forbids environment variables set on import; softquad._threads limits
the pools through threadpoolctl instead, with file-name prefix keys (an internal-API key such
as {"openblas": 1} matches no library: threadpoolctl compares prefixes and user APIs). Each
check runs in a fresh interpreter, so that pools limited by other tests do not hide a miss.
"""

from __future__ import annotations

import importlib.util
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src"
THREAD_VARS = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS", "MKL_CBWR")


def _run(code: str) -> dict:
    env = {k: v for k, v in os.environ.items() if k not in THREAD_VARS and k != "SOFTQUAD_KEEP_THREADS"}
    env["PYTHONPATH"] = f"{SRC}{os.pathsep}{env.get('PYTHONPATH', '')}"
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_import_sets_no_environment_variable():
    got = _run(
        "import json, os\n"
        "before = dict(os.environ)\n"
        "import softquad, softquad.fem.assembly, softquad.solvers.linear\n"
        "print(json.dumps({k: v for k, v in os.environ.items() if before.get(k) != v}))\n"
    )
    assert got == {}


def test_configure_threads_limits_numpy_and_scipy_openblas():
    got = _run(
        "import json, numpy, scipy.linalg, threadpoolctl\n"
        "from softquad._threads import configure_threads\n"
        "configure_threads(1000)\n"
        "print(json.dumps([(i['prefix'], i['num_threads']) for i in threadpoolctl.threadpool_info()"
        " if i['internal_api'] == 'openblas']))\n"
    )
    assert got, "no OpenBLAS found: NumPy / SciPy wheels ship one"
    assert all(n == 1 for _, n in got), got


@pytest.mark.skipif(importlib.util.find_spec("pypardiso") is None, reason="pypardiso (MKL) not installed")
def test_pardiso_solver_fixes_mkl_threads_and_cnr_branch():
    got = _run(
        "import json, numpy as np, threadpoolctl\n"
        "from softquad.solvers.linear import CBWR_BRANCHES, PardisoSPD\n"
        "indptr, indices = np.array([0, 1, 2]), np.array([0, 1])\n"
        "s = PardisoSPD(indptr, indices, np.array([0, 1]), 2)\n"
        "s.factor(np.array([2.0, 4.0]))\n"
        "x = s.solve(np.array([2.0, 2.0]))\n"
        "mkl = [i['num_threads'] for i in threadpoolctl.threadpool_info() if i['internal_api'] == 'mkl']\n"
        "r = s.reproducibility\n"
        "print(json.dumps({'x': x.tolist(), 'mkl': mkl, 'requested': r['requested'], 'status': r['status'],"
        " 'active': r['active'], 'branches': CBWR_BRANCHES}))\n"
    )
    assert got["x"] == pytest.approx([1.0, 0.5], rel=1e-15)  # via a Cholesky factor: round-off
    assert got["mkl"] and all(n == 1 for n in got["mkl"]), got["mkl"]
    # the default is the fixed AVX2 branch, or AUTO (fixed per process) where MKL refuses AVX2
    assert got["requested"] in ("AVX2", "AUTO") and got["status"] == 0
    assert got["active"] == got["branches"][got["requested"]]


_LARGE_SOLVER = (
    "import json, numpy as np, threadpoolctl\n"
    "from softquad._threads import LARGE_SYSTEM, mkl_threads\n"
    "from softquad.solvers.linear import PardisoSPD\n"
    "n = LARGE_SYSTEM\n"
    "s = PardisoSPD(np.arange(n + 1), np.arange(n), np.arange(n), n)\n"
    "s.factor(np.full(n, 4.0))\n"
    "x = s.solve(np.ones(n))\n"
    "mkl = [i['num_threads'] for i in threadpoolctl.threadpool_info() if i['internal_api'] == 'mkl']\n"
    "print(json.dumps({'x': float(x.max()), 'mkl': mkl, 'want': mkl_threads()}))\n"
)


@pytest.mark.skipif(importlib.util.find_spec("pypardiso") is None, reason="pypardiso (MKL) not installed")
def test_large_systems_get_a_fixed_mkl_pool_of_the_cores():
    got = _run(_LARGE_SOLVER)
    cores = len(os.sched_getaffinity(0))
    assert got["x"] == pytest.approx(0.25, rel=1e-15)
    assert got["want"] == min(cores, 2)
    assert got["mkl"] and all(n == got["want"] for n in got["mkl"]), got


@pytest.mark.skipif(importlib.util.find_spec("pypardiso") is None, reason="pypardiso (MKL) not installed")
def test_a_worker_that_sets_one_mkl_thread_keeps_one_on_large_systems():
    # what softquad.sweep.execute.limit_threads does in sweep and ROM-training workers
    got = _run("import os\nos.environ['MKL_NUM_THREADS'] = '1'\n" + _LARGE_SOLVER)
    assert got["want"] == 1
    assert got["mkl"] and all(n == 1 for n in got["mkl"]), got
