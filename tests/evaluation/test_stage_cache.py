"""The stage cache of ``reproduce`` cannot serve results of other code."""

import sys

import pytest

from nnfdi.evaluation import _runs, smoke_settings
from nnfdi.evaluation._settings import STAGE_CODE, code_fingerprint, source_fingerprint


def test_source_fingerprint_follows_every_file_of_a_package(tmp_path, monkeypatch):
    pkg = tmp_path / "fdipkg"
    (pkg / "sub").mkdir(parents=True)
    (pkg / "__init__.py").write_text("")
    (pkg / "sub" / "__init__.py").write_text("")
    (pkg / "sub" / "kernel.py").write_text("def f():\n    return 1\n")
    (pkg / "other.py").write_text("x = 1\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    first = source_fingerprint(["fdipkg"])
    assert source_fingerprint(["fdipkg"]) == first
    (pkg / "sub" / "kernel.py").write_text("def f():\n    return 2\n")
    changed = source_fingerprint(["fdipkg"])
    assert changed != first
    # a module alone covers only its own file
    single = source_fingerprint(["fdipkg.other"])
    (pkg / "sub" / "kernel.py").write_text("def f():\n    return 3\n")
    assert source_fingerprint(["fdipkg.other"]) == single
    assert source_fingerprint(["fdipkg"]) != changed
    sys.modules.pop("fdipkg", None)
    with pytest.raises(ValueError, match="no module"):
        source_fingerprint(["fdipkg_absent"])


def test_every_stage_kind_names_real_code():
    assert {code_fingerprint(kind) for kind in STAGE_CODE}  # every module exists
    assert code_fingerprint("calibration") != code_fingerprint("models")


def test_changing_a_stages_code_recomputes_it(tmp_path, monkeypatch):
    settings = smoke_settings()
    code = {"models": "code-1"}
    monkeypatch.setattr(_runs, "code_fingerprint", lambda kind: code[kind])
    first = _runs.StageCache(tmp_path)
    _runs.structure_stage(tmp_path, settings, first)
    assert first.computed == ["structure"]
    again = _runs.StageCache(tmp_path)
    _runs.structure_stage(tmp_path, settings, again)
    assert again.reused == ["structure"] and not again.computed
    code["models"] = "code-2"  # the code of the models changed
    changed = _runs.StageCache(tmp_path)
    _runs.structure_stage(tmp_path, settings, changed)
    assert changed.computed == ["structure"]
