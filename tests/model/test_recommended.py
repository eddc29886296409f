"""The records that ship with the package: no path of the machine that made them."""

import json
import ntpath
import posixpath
from pathlib import Path

import pytest

import stereohead

PACKAGE = Path(stereohead.__file__).resolve().parent
SHIPPED = [PACKAGE / "pretrained" / "recommended" / "model.json",
           PACKAGE / "pretrained" / "recommended" / "validation.json",
           PACKAGE / "patterns" / "box_errors.json"]


def _strings(value):
    if isinstance(value, str):
        yield value
    elif isinstance(value, dict):
        for v in value.values():
            yield from _strings(v)
    elif isinstance(value, list):
        for v in value:
            yield from _strings(v)


@pytest.mark.parametrize("path", SHIPPED, ids=lambda p: p.name)
def test_shipped_records_hold_no_absolute_path(path):
    strings = list(_strings(json.loads(path.read_text())))
    absolute = [s for s in strings if posixpath.isabs(s) or ntpath.isabs(s) or s.startswith("~")]
    assert not absolute


def test_the_shipped_records_still_name_their_datasets():
    model = json.loads(SHIPPED[0].read_text())
    assert [d["path"] for d in model["training"]["data"]] == ["W-truth", "W-jitter"]
    validation = json.loads(SHIPPED[1].read_text())
    assert len(validation["datasets"]) == 7 and all(d["path"] and len(d["manifest_sha256"]) == 64
                                                    for d in validation["datasets"])
