"""The adjustment package's parts: AdjustOptions, the two backends of the normal equations and
the Schur complement (compiled twin against NumPy definition), backend="numpy" running no
compiled code, and the package's layout rules (numba only in conventions/kernels/, one
projection call site)."""

from __future__ import annotations

import ast
import dataclasses
import inspect
import pathlib

import numpy as np
import pytest
from numba.core.registry import CPUDispatcher

import conventions.kernels.adjustment as kernels
from conventions import BlockOptions, adjust, make_block
from conventions.adjustment import AdjustOptions
from conventions.adjustment import normal_equations as neq
from conventions.adjustment.problem import build_problem

SMALL = dict(n_strips=2, images_per_strip=5, tie_points_per_image=50, camera_prior_sigma=0.05)
PACKAGE = pathlib.Path(__file__).resolve().parents[1] / "conventions" / "adjustment"


def _start(seed=7, **kw):
    return make_block(BlockOptions(seed=seed, **{**SMALL, **kw})).perturbed(seed=1)


def _no_compiled_code(monkeypatch):
    """Make every call of a compiled function from Python raise: the adjustment's kernel entry
    points by name, and every numba dispatcher (the Jacobian kernels wherever they live)."""

    def refuse(*args, **kwargs):
        raise AssertionError("a compiled kernel was called")

    monkeypatch.setattr(kernels, "accumulate_normal_equations", refuse)
    monkeypatch.setattr(kernels, "schur_complement", refuse)
    monkeypatch.setattr(CPUDispatcher, "__call__", refuse, raising=False)


@pytest.mark.parametrize("kw", [dict(), dict(parametrisation="local", method="gn"),
                                dict(interior=("f", "x0"), gcp="fixed", fixed_cameras=[0])], ids=str)
def test_numpy_backend_runs_no_compiled_code_and_agrees_with_numba(monkeypatch, kw):
    s = _start()
    with monkeypatch.context() as m:
        _no_compiled_code(m)
        with pytest.raises(AssertionError, match="a compiled kernel was called"):
            adjust(s, backend="numba", max_iterations=2, **kw)  # the guard does catch compiled calls
        ref = adjust(s, backend="numpy", **kw)
    fast = adjust(s, backend="numba", **kw)
    assert ref.status == fast.status and ref.iterations == fast.iterations, (ref.status, fast.status)
    np.testing.assert_allclose(ref.block.positions(), fast.block.positions(), rtol=0, atol=1e-9)
    # rotations: far below their precision (the self-calibrating case converges slowly, in a flat valley)
    angle_std = np.nanmin(ref.exterior_std[:, 3:])
    np.testing.assert_allclose(ref.block.rotations(), fast.block.rotations(), rtol=0, atol=1e-8 * angle_std)
    np.testing.assert_allclose(ref.block.X_world, fast.block.X_world, rtol=0, atol=1e-9)
    assert ref.cost == pytest.approx(fast.cost, rel=1e-10)
    np.testing.assert_allclose(ref.exterior_std, fast.exterior_std, rtol=1e-9)
    if kw.get("interior"):
        np.testing.assert_allclose(ref.interior_std, fast.interior_std, rtol=1e-9)


@pytest.mark.parametrize("kw", [dict(), dict(gcp="fixed", fixed_cameras=[2, 5], camera_priors=False),
                                dict(interior=("f", "x0", "y0"), parametrisation="local")], ids=str)
def test_compiled_normal_equations_and_schur_complement_equal_numpy(kw):
    problem = build_problem(_start(seed=3), AdjustOptions(**kw))
    state = problem.start
    lin = problem.linearise(state, problem.evaluate(state))
    ref = neq.normal_equations_numpy(problem, lin)
    fast = neq.normal_equations_numba(problem, lin)
    for name in ("U", "V", "W", "b_cam", "b_pt"):
        a, b = getattr(ref, name), getattr(fast, name)
        np.testing.assert_allclose(b, a, rtol=1e-12, atol=1e-12 * np.abs(a).max(), err_msg=name)
    V_inv, _ = neq.inverse_3x3(ref.V)
    S_ref, rhs_ref = neq.reduced_system_numpy(problem, ref, ref.U, V_inv)
    S_fast, rhs_fast = neq.reduced_system_numba(problem, ref, ref.U, V_inv)
    scale = np.abs(S_ref).max()
    np.testing.assert_allclose(S_fast.toarray(), S_ref.toarray(), rtol=0, atol=1e-12 * scale)
    np.testing.assert_allclose(rhs_fast, rhs_ref, rtol=0, atol=1e-12 * np.abs(rhs_ref).max())
    np.testing.assert_allclose(S_ref.toarray(), S_ref.toarray().T, rtol=0, atol=1e-12 * scale)


def test_inverse_3x3_is_the_inverse():
    rng = np.random.default_rng(4)
    M = rng.normal(size=(50, 3, 3)) + 3 * np.eye(3)
    inv, det = neq.inverse_3x3(M)
    np.testing.assert_allclose(inv @ M, np.broadcast_to(np.eye(3), M.shape), atol=1e-12)
    np.testing.assert_allclose(det, np.linalg.det(M), rtol=1e-12)


# ---------------------------------------------------------------------------------------------
# AdjustOptions


def test_options_defaults_are_the_keyword_defaults():
    params = inspect.signature(adjust).parameters
    fields = {f.name: f.default for f in dataclasses.fields(AdjustOptions)}
    assert set(fields) == set(params) - {"block", "options"}
    for name, default in fields.items():
        assert params[name].default == default, name
        assert params[name].kind is inspect.Parameter.KEYWORD_ONLY, name


def test_options_object_gives_the_keywords_result():
    s = _start(seed=8)
    kw = dict(parametrisation="local", fixed_cameras=[1], ftol=1e-12, covariance=False)
    a = adjust(s, **kw)
    b = adjust(s, options=AdjustOptions(**kw))
    np.testing.assert_array_equal(a.block.positions(), b.block.positions())
    assert a.cost == b.cost and a.options == b.options and a.history[-1]["cost"] == b.history[-1]["cost"]


def test_options_normalise_and_are_frozen():
    o = AdjustOptions(interior=["x0", "f"], fixed_cameras=np.array([4, 1, 4]), max_iterations=np.int64(5))
    assert o.interior == ("x0", "f") and o.fixed_cameras == (1, 4) and type(o.max_iterations) is int
    assert all(type(i) is int for i in o.fixed_cameras)
    with pytest.raises(dataclasses.FrozenInstanceError):
        o.method = "gn"


@pytest.mark.parametrize(
    "kwargs, error, match",
    [
        (dict(ftol=-1.0), ValueError, r"ftol must be a finite number >= 0, got -1.0"),
        (dict(xtol=float("nan")), ValueError, r"xtol must be a finite number >= 0, got nan"),
        (dict(initial_lambda="small"), ValueError, r"initial_lambda must be a finite number >= 0, got 'small'"),
        (dict(loss_scale="3"), ValueError, r"loss_scale must be > 0 \(units of sigma\), got '3'"),
        (dict(covariance="yes"), TypeError, r"covariance must be True or False, got 'yes'"),
        (dict(camera_priors=None), TypeError, r"camera_priors must be True or False, got None"),
        (dict(fixed_cameras=[1.5]), TypeError, r"fixed_cameras must be integer camera indices, got \[1.5\]"),
        (dict(backend="cuda"), ValueError, r"backend must be 'numba' or 'numpy', got 'cuda'"),
        (dict(on_divergence="warn"), ValueError, r"on_divergence must be 'raise' or 'return', got 'warn'"),
        (dict(interior=("f", "f")), ValueError, r"interior lists a parameter twice: \('f', 'f'\)"),
    ],
)
def test_bad_options_name_the_value(kwargs, error, match):
    with pytest.raises(error, match=match):
        AdjustOptions(**kwargs)
    with pytest.raises(error, match=match):
        adjust(_start(seed=1), **kwargs)


def test_options_and_keywords_together_are_refused():
    s = _start(seed=1)
    with pytest.raises(TypeError, match=r"options= together with the keyword\(s\) \['method', 'backend'\]"):
        adjust(s, options=AdjustOptions(), method="gn", backend="numpy")
    with pytest.raises(TypeError, match="options must be a conventions.adjustment.AdjustOptions, got dict"):
        adjust(s, options={"method": "gn"})


# ---------------------------------------------------------------------------------------------
# layout


def _sources():
    return sorted(PACKAGE.glob("*.py"))


def test_numba_is_imported_only_by_the_kernels():
    for path in _sources():
        for node in ast.walk(ast.parse(path.read_text())):
            names = ([a.name for a in node.names] if isinstance(node, ast.Import) else
                     [node.module or ""] if isinstance(node, ast.ImportFrom) else [])
            assert not any(n.split(".")[0] in ("numba", "llvmlite") for n in names), (path.name, names)


#: the batched projections the adjustment may evaluate through (today's and its public successor)
PROJECTIONS = {"_project_batch", "project_observations"}


def test_the_projection_has_one_call_site():
    calls = [(path.name, node.lineno) for path in _sources() for node in ast.walk(ast.parse(path.read_text()))
             if isinstance(node, ast.Call) and (getattr(node.func, "attr", None) in PROJECTIONS
                                                or getattr(node.func, "id", None) in PROJECTIONS)]
    assert len(calls) == 1 and calls[0][0] == "problem.py", calls


def test_functions_are_short_with_few_positional_parameters():
    for path in _sources() + [PACKAGE.parent / "kernels" / "adjustment.py"]:
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                n_positional = len(node.args.posonlyargs) + len(node.args.args)
                assert n_positional < 12, (path.name, node.name, n_positional)
                assert node.end_lineno - node.lineno < 80, (path.name, node.name)
