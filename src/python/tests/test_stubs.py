"""The type stubs (_wholearm.pyi) describe the extension module as built:
the same public functions, classes and class members, and a docstring on each."""

import ast
import pathlib

import wholearm
from wholearm import _wholearm

STUB = pathlib.Path(wholearm.__file__).with_name("_wholearm.pyi")


def stub_tree():
    return ast.parse(STUB.read_text())


def public(names):
    return {n for n in names if not n.startswith("_") or n == "__version__"}


def test_stub_is_installed_with_the_package():
    assert STUB.exists()
    assert STUB.with_name("py.typed").exists()


def test_stub_names_match_the_module():
    tree = stub_tree()
    top = set()
    for node in tree.body:
        if isinstance(node, (ast.FunctionDef, ast.ClassDef)):
            top.add(node.name)
        elif isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name):
            top.add(node.target.id)
    top = public(top) - {"_Path", "_F64"}
    module = public(n for n in dir(_wholearm) if n not in {"wholearm"})
    assert top == module - {"__doc__", "__file__", "__loader__", "__name__", "__package__", "__spec__", "__all__"}


def test_stub_classes_list_the_real_members_and_every_item_is_documented():
    for node in stub_tree().body:
        if not isinstance(node, ast.ClassDef):
            continue
        cls = getattr(_wholearm, node.name)
        members = {n.name for n in node.body if isinstance(n, ast.FunctionDef)}
        members |= {n.target.id for n in node.body if isinstance(n, ast.AnnAssign)}
        if node.name == "Report":
            continue  # fields come from the verify report (test_identity checks them)
        for m in public(members) - {"__eq__"}:
            if node.name in ("InputError",) and m in ("field", "reason"):
                continue  # set on each instance
            assert hasattr(cls, m), f"{node.name}.{m} is in the stub but not in the module"
        real = {m for m in dir(cls) if not m.startswith("_")} - {"args", "with_traceback", "add_note"}
        assert real <= members | {"field", "reason"}, f"{node.name}: {real - members} missing from the stub"
    for name in public(dir(_wholearm)):
        obj = getattr(_wholearm, name)
        if callable(obj):
            assert obj.__doc__, f"{name} has no docstring"
