"""Wording the report derives from numbers."""

from __future__ import annotations

import math

from flexjoint.report import single_pd_words


def test_single_pd_words_follow_the_numbers() -> None:
    assert single_pd_words({"diverged": True, "diverged_at_s": 1.26, "cost": math.inf}) == "diverges (at t = 1.26 s)"
    assert single_pd_words({"diverged": False, "cost": 6.5, "settling_time_s": 1.2, "final_error": 1e-9}) == \
        "stable and tracks, J = 6.5 rad"
    words = single_pd_words({"diverged": False, "cost": 312.4, "settling_time_s": None, "final_error": 1.73})
    assert words == "bounded, does not track: J = 312.4 rad, |e1| = 1.73 rad at the end"
    assert "stable" not in words
