"""A trial is the same to the last bit on every CPU (comanwalk.exact): no BLAS and no
CPU-dispatched numpy loop makes a trial's numbers, and numba contracts nothing into FMA.

* The exact-results gait set (comanwalk.tools.exact_set: walks, falls, both speeds, the
  compensated and link servos, RLPF's draws) run with numpy's dispatched loops switched off
  (``NPY_DISABLE_CPU_FEATURES`` naming every dispatch target this CPU uses: AVX-512 and AVX2
  here) prints the same bits as the default run, and both equal the committed file
  ``tests/data/exact_trials.json``.
* The machine code of every compiled kernel holds no FMA instruction (a fastmath control
  shows that the search finds them where LLVM makes them).
* The modules of the trial path call no BLAS, LAPACK, einsum or dispatched ufunc (a static
  check of their source).
"""

from __future__ import annotations

import ast
import json
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

import comanwalk

PACKAGE = Path(comanwalk.__file__).resolve().parent
EXACT_FILE = Path(__file__).resolve().parent / "data" / "exact_trials.json"


def _run_set(env_extra: dict[str, str]) -> subprocess.Popen:
    env = dict(os.environ, **env_extra)
    return subprocess.Popen(
        [sys.executable, "-m", "comanwalk.tools.exact_set"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
    )


def _result(proc: subprocess.Popen) -> dict:
    out, err = proc.communicate(timeout=600)
    assert proc.returncode == 0, err[-2000:]
    return json.loads(out)


def _differences(a: dict, b: dict) -> list[str]:
    diffs = []
    for label in sorted(set(a["gaits"]) | set(b["gaits"])):
        ga, gb = a["gaits"].get(label), b["gaits"].get(label)
        if ga is None or gb is None:
            diffs.append(f"{label}: only on one side")
            continue
        if ga["plan"] != gb["plan"]:
            diffs.append(f"{label}: plan")
        for k in sorted(set(ga["record"]) | set(gb["record"])):
            if ga["record"].get(k) != gb["record"].get(k):
                diffs.append(f"{label}: {k} {ga['record'].get(k)} != {gb['record'].get(k)}")
    if a["search"] != b["search"]:
        diffs.append("search draws")
    return diffs


@pytest.mark.slow
def test_the_gait_set_is_bit_identical_without_numpys_dispatched_loops_and_as_committed():
    from numpy._core._multiarray_umath import __cpu_dispatch__, __cpu_features__

    in_use = [t for t in __cpu_dispatch__ if __cpu_features__.get(t)]
    plain = _run_set({})
    baseline = _run_set({"NPY_DISABLE_CPU_FEATURES": " ".join(in_use)}) if in_use else None
    default = _result(plain)
    committed = json.loads(EXACT_FILE.read_text())
    assert _differences(default, committed) == [], (
        "the gait set differs from tests/data/exact_trials.json (an intended change of a "
        "trial's bits: regenerate it with python -m comanwalk.tools.exact_set --write)"
    )
    if baseline is None:
        pytest.skip("numpy dispatches nothing beyond its baseline on this CPU")
    off = _result(baseline)
    assert not any(off["numpy_dispatch"].values()), off["numpy_dispatch"]
    assert _differences(default, off) == []


# -- no FMA in the compiled kernels --------------------------------------------------------
_FMA = re.compile(r"\bv?f(?:n)?m(?:add|sub)(?:sub|add)?(?:132|213|231)?[sp][sd]\b")


def _fresh_asm(dispatcher) -> str:
    """The machine code of a kernel compiled anew for its signatures (cached code cannot be
    inspected), with its own options but the cache."""
    import numba

    opts = {k: v for k, v in dispatcher.targetoptions.items() if k != "cache"}
    fresh = numba.njit(**opts)(dispatcher.py_func)
    for sig in dispatcher.signatures:
        fresh.compile(sig)
    return "".join(fresh.inspect_asm().values())


@pytest.mark.slow
def test_no_compiled_kernel_contains_an_fma_instruction():
    import numba
    import numpy as np
    from numba.core.registry import CPUDispatcher

    from comanwalk.config import Config, with_settings
    from comanwalk.gait import preview_kernels
    from comanwalk.robot import ik, kernels
    from comanwalk.runs.trial import run_trial
    from comanwalk.sim import kernel, kernel_math

    for settings in ([], ["gait.feedforward=dynamic", "sim.actuators.servo=link"]):
        run_trial(0.04, 0.06, 0.05, with_settings(Config(), settings))  # compiles every kernel
    eye = np.eye(3)[None]  # and the batched IK, which a trial's fused posture does not call
    ik.leg_ik("L", np.array([[0.0, 0.0, 0.5]]), eye, np.array([[0.0, 0.07, 0.09]]), eye)
    checked = {}
    for mod in (kernels, preview_kernels, kernel, kernel_math):
        for name in dir(mod):
            f = getattr(mod, name)
            if isinstance(f, CPUDispatcher) and f.signatures:
                asm = _fresh_asm(f)
                checked[f"{mod.__name__}.{name}"] = len(_FMA.findall(asm))
    kernel_names = ("forward_kinematics", "leg_ik", "posture_iterations", "joint_torques")
    for name in (*kernel_names, "cart_table", "interp_rows", "run_steps"):
        assert any(k.endswith("." + name) for k in checked), name
    assert {k: v for k, v in checked.items() if v} == {}

    @numba.njit(fastmath=True)
    def control(a, b, c):  # a*b + c under fastmath: LLVM makes an FMA where the CPU has one
        out = np.empty_like(a)
        for i in range(a.shape[0]):
            out[i] = a[i] * b[i] + c[i]
        return out

    from llvmlite import binding

    x = np.ones(16)
    control(x, x, x)
    if binding.get_host_cpu_features().get("fma"):
        assert _FMA.findall("".join(control.inspect_asm().values()))


def test_numba_loads_without_svml_and_caches_outside_the_checkout():
    code = (
        "import os, comanwalk, numba\n"
        "print(numba.config.USING_SVML, os.environ['NUMBA_DISABLE_INTEL_SVML'],"
        " numba.config.CACHE_DIR)"
    )
    env = {k: v for k, v in os.environ.items() if not k.startswith("NUMBA_")}
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, env=env, check=True
    ).stdout.split()
    assert out[:2] == ["False", "1"]
    assert not Path(out[2]).resolve().is_relative_to(PACKAGE.parent)


# -- a static check of the trial path ------------------------------------------------------
#: Modules whose code makes a trial's numbers (the plan, preview control, the IK and the
#: feed-forward, the simulation's Python side and its measures, the reward, RLPF's draws).
TRIAL_PATH = (
    "gait/pattern.py",
    "gait/planner.py",
    "gait/preview.py",
    "gait/trajectory.py",
    "robot/kinematics.py",
    "robot/ik.py",
    "robot/model.py",
    "physics/actuators.py",
    "physics/ground.py",
    "physics/support.py",
    "sim/world.py",
    "sim/reference.py",
    "sim/schedule.py",
    "sim/measures.py",
    "sim/compiled.py",
    "outcome/reward.py",
    "outcome/criteria.py",
    "runs/trial.py",
    "search/rlpf.py",
    "search/weights.py",
    "exact.py",
)

#: numpy names that call BLAS or LAPACK, einsum, or a CPU-dispatched transcendental loop.
FORBIDDEN_NUMPY = frozenset(
    "dot vdot inner outer matmul einsum tensordot kron cross linalg sin cos tan arcsin "
    "arccos arctan arctan2 sinh cosh tanh arcsinh arccosh arctanh exp exp2 expm1 log log2 "
    "log10 log1p logaddexp power float_power hypot cbrt interp convolve polyval".split()
)

#: Functions of the trial-path modules allowed to use them: the scipy/LAPACK cross-check of
#: the preview controller's Riccati solution (never a trial's gains).
ALLOWED = {("gait/preview.py", "_solve_with_scipy"), ("gait/preview.py", "_riccati_ok")}


def _violations(rel: str) -> list[str]:
    tree = ast.parse((PACKAGE / rel).read_text())
    found = []

    def visit(node, func):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            func = node.name
        if (rel, func) not in ALLOWED:
            if isinstance(node, ast.BinOp) and isinstance(node.op, ast.MatMult):
                found.append(f"{rel}:{node.lineno} @ (BLAS)")
            if (
                isinstance(node, ast.Attribute)
                and isinstance(node.value, ast.Name)
                and node.value.id in ("np", "numpy")
                and node.attr in FORBIDDEN_NUMPY
            ):
                found.append(f"{rel}:{node.lineno} np.{node.attr}")
            if isinstance(node, ast.Attribute) and node.attr == "dot":
                found.append(f"{rel}:{node.lineno} .dot (BLAS)")
            names = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                names = [node.module or ""]
            found.extend(f"{rel}:{node.lineno} import {n}" for n in names if n.startswith("scipy"))
        for child in ast.iter_child_nodes(node):
            visit(child, func)

    visit(tree, None)
    return found


def test_the_trial_path_calls_no_blas_einsum_or_dispatched_numpy_loop():
    assert [v for rel in TRIAL_PATH for v in _violations(rel)] == []


def test_the_static_check_finds_what_it_forbids(tmp_path, monkeypatch):
    bad = (
        "import numpy as np\nimport scipy.linalg\n"
        "def f(a, b):\n    return np.sin(a) @ b + a.dot(b) + np.einsum('i,i', a, b)\n"
    )
    (tmp_path / "bad.py").write_text(bad)
    monkeypatch.setattr(sys.modules[__name__], "PACKAGE", tmp_path)
    found = " ".join(_violations("bad.py"))
    for what in ("import scipy.linalg", "np.sin", "@ (BLAS)", ".dot (BLAS)", "np.einsum"):
        assert what in found


def test_the_quaternion_of_a_rotation_matrix_is_scipys_to_rounding():
    """comanwalk.exact.matrix_quaternion (Shepperd's method in plain floats, which places the
    robot's base) against scipy's, on random rotations and the four branches' edge cases."""
    import numpy as np
    from scipy.spatial.transform import Rotation

    from comanwalk.exact import matrix_quaternion

    rots = list(Rotation.random(500, random_state=4))
    rots += [Rotation.from_rotvec(v) for v in np.pi * np.eye(3)]  # 180° about each axis
    rots += [Rotation.identity()]
    for r in rots:
        got = np.array(matrix_quaternion(r.as_matrix()))
        want = r.as_quat()
        if np.dot(got, want) < 0:
            want = -want  # q and -q are one rotation
        assert np.abs(got - want).max() < 1e-12
    assert matrix_quaternion(np.eye(3)) == (0.0, 0.0, 0.0, 1.0)


def test_every_cached_kernel_and_what_it_calls_is_in_the_cache_digest():
    """A file that defines cached kernels, or compiled functions they call, changes the
    digest the cache is filed under; each cached kernel is filed there, not by its path."""
    from comanwalk import _numba_cache
    from comanwalk.robot import kernels
    from comanwalk.sim import kernel

    compiled = sorted(
        str(p.relative_to(PACKAGE))
        for p in PACKAGE.rglob("*.py")
        if re.search(r"cache=True|ExternalFunction", p.read_text())
        and "tools" not in p.parts
        and p.name != "_numba_cache.py"
    )
    assert compiled == sorted(_numba_cache.KERNEL_SOURCES)
    digest = _numba_cache.kernel_digest()[:20]
    for fn in (kernels.forward_kinematics, kernel.run_steps):
        assert isinstance(fn._cache._impl._locator, _numba_cache.KernelCacheLocator)
        assert f"kernels-{digest}" in Path(fn._cache._cache_path).parts


def test_the_cache_digest_changes_with_any_kernel_source(tmp_path, monkeypatch):
    from comanwalk import _numba_cache

    for rel in _numba_cache.KERNEL_SOURCES:
        (tmp_path / rel).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / rel).write_bytes((PACKAGE / rel).read_bytes())
    monkeypatch.setattr(_numba_cache, "PACKAGE", tmp_path)
    digests = set()
    for rel in (None, *_numba_cache.KERNEL_SOURCES):
        if rel is not None:
            (tmp_path / rel).write_text((tmp_path / rel).read_text() + "\n# edited\n")
        _numba_cache.kernel_digest.cache_clear()
        digests.add(_numba_cache.kernel_digest())
    _numba_cache.kernel_digest.cache_clear()
    assert len(digests) == 1 + len(_numba_cache.KERNEL_SOURCES)
