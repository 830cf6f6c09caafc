"""The public surface: every function and class documented, every native name in the stubs."""
import ast
import inspect
from pathlib import Path

import vehicle_vision as vv
from vehicle_vision import _native, batch

MODULES = [vv, vv.pisala, vv.lanes, vv.signs, vv.vehicles, vv.pedestrians, batch]


def public(mod):
    names = getattr(mod, "__all__", None) or [n for n in dir(mod) if not n.startswith("_")]
    for n in names:
        obj = getattr(mod, n)
        if callable(obj) and not inspect.ismodule(obj):
            yield f"{mod.__name__}.{n}", obj


def test_every_public_callable_has_a_docstring():
    missing = [name for m in MODULES for name, obj in public(m) if not (obj.__doc__ or "").strip()]
    assert not missing, missing
    for cls in (vv.Context, vv.Camera, vv.pisala.LineDetector, vv.lanes.LaneDetector, vv.signs.SignDetector):
        for n, f in inspect.getmembers(cls):
            if not n.startswith("_") and callable(f):
                assert (f.__doc__ or "").strip(), f"{cls.__name__}.{n}"


def test_stubs_name_every_native_item():
    stub = ast.parse((Path(vv.__file__).parent / "_native.pyi").read_text())
    stubbed = {n.name for n in stub.body if isinstance(n, (ast.FunctionDef, ast.ClassDef))}
    native = {n for n in dir(_native) if not n.startswith("_")}
    assert native == stubbed, (native - stubbed, stubbed - native)
