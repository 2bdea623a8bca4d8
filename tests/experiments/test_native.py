"""The runtime's compiled modules: which are imported, and which are out of date."""

from __future__ import annotations

import importlib
import importlib.machinery
import os
from pathlib import Path

import pytest

from experiments import native


def test_every_module_compiled_is_a_source_of_decoynet_and_imported_compiled() -> None:
    for module in native.MODULES:
        assert native.source(module).is_file(), module
    for module in native.compiled():
        assert importlib.import_module(module).__file__ == str(native.extension(module))


def test_an_extension_older_than_its_source_is_stale(tmp_path: Path,
                                                     monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(native, "ROOT", tmp_path)
    suffix = importlib.machinery.EXTENSION_SUFFIXES[0]
    (tmp_path / "agents").mkdir()
    src = tmp_path / "agents" / "inbox.py"
    ext = tmp_path / "agents" / f"inbox{suffix}"
    src.write_text("")
    ext.write_bytes(b"")
    os.utime(ext, (1.0, 1.0))
    assert native.compiled() == ["agents.inbox"]
    assert native.stale() == ["agents.inbox"]
    os.utime(ext, None)
    os.utime(src, (1.0, 1.0))
    assert native.stale() == []
    native.clean()
    assert not ext.exists() and src.exists()
