"""Packaging: ``pip install 'flexjoint[all]'`` installs every optional feature."""

from __future__ import annotations

import re
from pathlib import Path

import tomllib

ROOT = Path(__file__).resolve().parents[1]
#: Extras that are tool sets for developers, not features.
NOT_FEATURES = {"all", "test", "dev"}


def test_the_all_extra_lists_every_feature_extra():
    extras = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))["project"]["optional-dependencies"]
    named = set()
    for req in extras["all"]:
        m = re.fullmatch(r"flexjoint\[([\w,\s-]+)\]", req.strip())
        if m:
            named |= {x.strip() for x in m.group(1).split(",")}
        else:  # a requirement listed directly must belong to some feature extra
            assert any(req in v for k, v in extras.items() if k not in NOT_FEATURES), req
    assert named == set(extras) - NOT_FEATURES
