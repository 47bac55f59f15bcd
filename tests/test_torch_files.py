"""Torch files are read without running code; a bad one names itself and says why in one line."""

from __future__ import annotations

import os
import pickle

import pytest
import torch

from unimax.encoder.artifact import load_encoder_artifact
from unimax.learning.checkpoint import load_checkpoint, save_checkpoint


class _Payload:
    def __reduce__(self):
        return (os.system, ("touch PWNED_BY_PICKLE",))


def test_a_malicious_pickle_is_refused_without_running_it(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    path = tmp_path / "encoder.pt"
    torch.save({"format": "unimax.encoder/1", "model": _Payload()}, path)
    for load, what in ((load_encoder_artifact, "encoder artifact"), (load_checkpoint, "checkpoint")):
        with pytest.raises(ValueError) as err:
            load(path)
        message = str(err.value)
        assert str(path) in message and f"not a readable {what}" in message and "system" in message
        assert "weights_only=False" not in message and "\n" not in message
    assert not (tmp_path / "PWNED_BY_PICKLE").exists()


def test_truncated_and_foreign_files_name_themselves(tmp_path):
    good = save_checkpoint(tmp_path / "checkpoint.pt", {"x": torch.arange(1000)})
    cut = tmp_path / "cut.pt"
    cut.write_bytes(good.read_bytes()[:100])
    foreign = tmp_path / "foreign.pt"
    foreign.write_bytes(pickle.dumps({"a": 1})[:-1] + b"garbage")
    for path in (cut, foreign):
        with pytest.raises(ValueError, match=f"{path}: not a readable checkpoint"):
            load_checkpoint(path)
    with pytest.raises(FileNotFoundError, match="no encoder artifact at"):
        load_encoder_artifact(tmp_path / "missing.pt")
