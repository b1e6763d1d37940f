"""Reliability of the command line: a data-driven corpus of bad input.

Every case runs ``flexjoint.cli.main(argv)`` in a scratch directory (also the working
directory) and checks the contract of docs/method.md §8 for bad input:

* exit status 2;
* nothing on standard output;
* exactly one line on standard error, starting ``flexjoint: error:``, containing a
  substring that names the problem, and no traceback;
* nothing written or overwritten: the scratch directory (files, their bytes, and
  sub-directories) is identical before and after.

A few cases also run through a real ``python -m flexjoint`` subprocess.
``tests/test_cli.py`` already covers the basic ``simulate`` cases; this corpus extends
them to files, ``analyze``, ``tune`` and ``reproduce``. See ``docs/reliability.md``.
"""

from __future__ import annotations

import contextlib
import io
import json
import os
import shutil
import sqlite3
import subprocess
import sys
from pathlib import Path

import pytest

from flexjoint.cli import main

SRC = Path(__file__).resolve().parents[1] / "src"
PDPD = "kp1 = 1.0\nkd1 = 2.0\nkp2 = 3.0\nkd2 = 4.0\n"
FLR = "[flr1]\nkp = [1.0, -1.0]\nkd = [0.5, -0.5]\n[flr2]\nkp = [2.0, -2.0]\nkd = [0.1, -0.1]\n"
IS_ROOT = hasattr(os, "geteuid") and os.geteuid() == 0

#: Files every case may use, relative to the scratch directory (text or bytes).
FILES: dict[str, str | bytes] = {
    "pdpd.toml": PDPD,
    "fuzzy.toml": PDPD + FLR,
    "unknown_key.toml": PDPD + "ki = 1.0\n",
    "unknown_flr_key.toml": PDPD + FLR.replace("[flr2]", "ki = [1.0, 2.0]\n[flr2]"),
    "malformed.toml": "kp1 = [1\n",
    "duplicate.toml": PDPD + "kp1 = 5.0\n",
    "latin1.toml": "kp1 = 1.0 # réglage\n".encode("latin-1"),
    "utf16.toml": PDPD.encode("utf-16"),
    "wrong_type.toml": PDPD.replace("kp1 = 1.0", 'kp1 = "fast"'),
    "bool_gain.toml": PDPD.replace("kp1 = 1.0", "kp1 = true"),
    "nan_gain.toml": PDPD.replace("kd2 = 4.0", "kd2 = nan"),
    "inf_gain.toml": PDPD.replace("kp2 = 3.0", "kp2 = -inf"),
    "overflow_gain.toml": PDPD.replace("kp2 = 3.0", "kp2 = 1e999"),
    "flr_scalar.toml": PDPD + "flr1 = 3.0\n",
    "flr_short.toml": PDPD + FLR.replace("kp = [1.0, -1.0]", "kp = [1.0]"),
    "flr_strings.toml": PDPD + FLR.replace("kp = [2.0, -2.0]", 'kp = ["a", "b"]'),
    "flr_table.toml": PDPD + FLR.replace("kp = [1.0, -1.0]", "kp = {l = 1.0, u = -1.0}"),
    "huge_int.toml": PDPD.replace("kp1 = 1.0", "kp1 = 1" + "0" * 400),
    "huge_gain.toml": "kp1 = 1e200\nkd1 = 1e200\nkp2 = 1e200\nkd2 = 1e200\n",
    "single_kp0.toml": "kp = 0.0\nkd = 1.0\n",
    "include.toml": PDPD + 'include = "/etc/passwd"\n',
    "empty.toml": "",
    "pickle.toml": b"\x80\x04\x95\x10\x00\x00\x00\x00\x00\x00\x00}\x94\x8c\x03kp1\x94K\x01s.",
    # plant files (load_plant)
    "plant_nan_inertia.toml": "I_m = nan\n",
    "plant_negative_stiffness.toml": "k = -100.0\n",
    "plant_zero_link_inertia.toml": "I_l = 0.0\n",
    "plant_inf_mass.toml": "m = inf\n",
    "plant_unknown.toml": "I_m = 0.3\nJ = 1.0\n",
    "plant_text.toml": 'k = "stiff"\n',
    "plant_malformed.toml": "k = \n",
    "keep.txt": "keep me\n",
    "not_a_study.db": "this is not a SQLite database\n",
    "truncated.db": b"SQLite format 3\x00" + b"\x00" * 84,
    # search-space files (SearchSpace.from_toml)
    "good_space.toml": "[bounds]\nkp1 = [45.0, 60.0]\nkd1 = [8.0, 12.0]\nkp2 = [135.0, 150.0]\nkd2 = [7.0, 10.0]\n",
    "space_reversed.toml": "[bounds]\nkp1 = [10.0, 1.0]\n",
    "space_unknown.toml": "[bounds]\nki = [0.0, 1.0]\n",
    "space_unused.toml": "[bounds]\nflr1_kp_l = [0.1, 20.0]\n",
    "space_nan.toml": "[bounds]\nkd2 = [nan, 1.0]\n",
    "space_all_fixed.toml": "[fixed]\nkp1 = 1.0\nkd1 = 1.0\nkp2 = 1.0\nkd2 = 1.0\n",
    "space_top_level.toml": "kp1 = [0.0, 1.0]\n",
    "space_table.toml": "[bounds]\nkp1 = {lo = 0.0, hi = 1.0}\n",
    "space_huge_int.toml": "[bounds]\nkp1 = [0, 1" + "0" * 400 + "]\n",
    "flr_inf.toml": PDPD + FLR.replace("kp = [2.0, -2.0]", "kp = [2.0, inf]"),
    "flr_nan.toml": PDPD + FLR.replace("kd = [0.5, -0.5]", "kd = [nan, -0.5]"),
    "empty.db": b"",
}
DIRS = ("adir", "adir/inner", "dirlock.db.lock")
#: Symbolic links in the scratch directory: name -> target (relative to the scratch directory).
LINKS: dict[str, str] = {
    "study-link.db": "study.db",
    "space-link.toml": "good_space.toml",
    "linked.db.lock": "keep.txt",
    "dangling.db": "missing-target.db",
    "text-link.db": "not_a_study.db",
    "empty-link.db": "empty.db",
}
#: Hard links in the scratch directory: name -> existing file.
HARDLINKS: dict[str, str] = {"study-hard.db": "study.db"}
#: The studies below are made with the paper's tuner; name it (the default tuner may change).
PAPER = ("--tuner", "paper")

#: (id, argv, substring of the error line). ``{d}`` is the scratch directory.
CASES: list[tuple[str, list[str], str]] = [
    # ---- simulate: gains files
    ("sim-gains-directory", ["simulate", "--gains", "{d}/adir"], "is a directory"),
    ("sim-gains-under-file", ["simulate", "--gains", "{d}/keep.txt/g.toml"], "cannot read gains file"),
    ("sim-gains-latin1", ["simulate", "--controller", "pd-pd", "--gains", "{d}/latin1.toml"], "not UTF-8"),
    ("sim-gains-utf16", ["simulate", "--controller", "pd-pd", "--gains", "{d}/utf16.toml"], "not UTF-8"),
    ("sim-gains-duplicate", ["simulate", "--controller", "pd-pd", "--gains", "{d}/duplicate.toml"],
     "not valid TOML"),
    ("sim-gains-pickle", ["simulate", "--controller", "pd-pd", "--gains", "{d}/pickle.toml"], "gains file"),
    ("sim-gains-empty", ["simulate", "--controller", "pd-pd", "--gains", "{d}/empty.toml"], "needs kp1"),
    ("sim-gains-unknown-flr-key", ["simulate", "--gains", "{d}/unknown_flr_key.toml"], "'ki'"),
    ("sim-gains-include", ["simulate", "--controller", "pd-pd", "--gains", "{d}/include.toml"],
     "unknown key(s) 'include'"),
    ("sim-gains-bool", ["simulate", "--controller", "pd-pd", "--gains", "{d}/bool_gain.toml"],
     "must be a number"),
    ("sim-gains-inf", ["simulate", "--controller", "pd-pd", "--gains", "{d}/inf_gain.toml"], "finite"),
    ("sim-gains-overflow", ["simulate", "--controller", "pd-pd", "--gains", "{d}/overflow_gain.toml"], "finite"),
    ("sim-gains-flr-scalar", ["simulate", "--controller", "fuzzy-pd", "--gains", "{d}/flr_scalar.toml"], "flr1"),
    ("sim-gains-flr-strings", ["simulate", "--controller", "pd-fuzzy", "--gains", "{d}/flr_strings.toml"],
     "must be a number"),
    ("sim-single-needs-kp", ["simulate", "--controller", "single-pd", "--gains", "{d}/pdpd.toml"],
     "needs kp, kd"),
    ("sim-fuzzy-needs-flr", ["simulate", "--controller", "fuzzy-fuzzy", "--gains", "{d}/pdpd.toml"],
     "needs flr1, flr2"),
    # ---- simulate: values
    ("sim-seed-too-large", ["simulate", "--seed", "9223372036854775808"], "[0, 2**63 - 1]"),
    ("sim-seed-fraction", ["simulate", "--seed", "1.5"], "invalid int"),
    ("sim-duration-zero", ["simulate", "--duration", "0"], "duration must be positive"),
    ("sim-duration-inf", ["simulate", "--duration", "inf"], "duration must be finite"),
    ("sim-duration-not-multiple", ["simulate", "--duration", "0.07"], "whole number of control periods"),
    ("sim-control-period-zero", ["simulate", "--control-period", "0"], "control_period must be positive"),
    ("sim-dt-negative", ["simulate", "--dt", "-0.005"], "dt must be positive"),
    ("sim-amplitude-inf", ["simulate", "--disturbance", "uniform", "--amplitude", "inf"], "amplitude"),
    ("sim-amplitude-nan", ["simulate", "--disturbance", "uniform", "--amplitude", "nan"], "amplitude"),
    ("sim-x0-overflow", ["simulate", "--x0", "1e400", "0", "0", "0"], "x0 must be finite"),
    ("sim-x0-too-few", ["simulate", "--x0", "1", "2"], "expected 4 arguments"),
    ("sim-integrator", ["simulate", "--integrator", "rk45"], "invalid choice: 'rk45'"),
    ("sim-redraw", ["simulate", "--redraw", "never"], "invalid choice: 'never'"),
    ("sim-extra-positional", ["simulate", "extra"], "unrecognized arguments: extra"),
    ("sim-missing-value", ["simulate", "--controller"], "expected one argument"),
    # ---- plant parameters (simulate, analyze, tune)
    ("sim-plant-nan-inertia", ["simulate", "--plant", "{d}/plant_nan_inertia.toml"], "plant I_m must be finite"),
    ("sim-plant-negative-stiffness", ["simulate", "--plant", "{d}/plant_negative_stiffness.toml"],
     "plant k must be positive"),
    ("sim-plant-zero-inertia", ["simulate", "--plant", "{d}/plant_zero_link_inertia.toml"],
     "plant I_l must be positive"),
    ("sim-plant-inf-mass", ["simulate", "--plant", "{d}/plant_inf_mass.toml"], "plant m must be finite"),
    ("sim-plant-unknown-key", ["simulate", "--plant", "{d}/plant_unknown.toml"], "unknown key(s) 'J'"),
    ("sim-plant-text", ["simulate", "--plant", "{d}/plant_text.toml"], "must be a number"),
    ("sim-plant-malformed", ["simulate", "--plant", "{d}/plant_malformed.toml"], "plant file"),
    ("sim-plant-missing", ["simulate", "--plant", "{d}/missing.toml"], "plant file"),
    ("sim-plant-bad-no-output-dir", ["simulate", "--plant", "{d}/plant_nan_inertia.toml", "--output",
                                     "{d}/new_run"], "plant I_m must be finite"),
    ("ana-plant-negative-stiffness", ["analyze", "--plant", "{d}/plant_negative_stiffness.toml"],
     "plant k must be positive"),
    ("ana-plant-directory", ["analyze", "--plant", "{d}/adir"], "is a directory"),
    ("tune-plant-nan", ["tune", "--controller", "pd-pd", "--study", "{d}/new.db", "--plant",
                        "{d}/plant_nan_inertia.toml"], "plant I_m must be finite"),
    ("ana-bounds-nan", ["analyze", "--bounds", "0", "nan", "0", "0"], "L12 must be finite"),
    ("ana-bounds-negative", ["analyze", "--bounds", "0", "0", "-1", "0"], "L"),
    ("ana-bounds-too-few", ["analyze", "--bounds", "0", "0"], "expected 4 arguments"),
    # ---- simulate: output paths (the bad gains file must not create the output directory)
    ("sim-output-under-file", ["simulate", "--output", "{d}/keep.txt/run"], "cannot write to output directory"),
    ("sim-bad-gains-no-output-dir", ["simulate", "--gains", "{d}/malformed.toml", "--output", "{d}/new_run"],
     "not valid TOML"),
    # ---- analyze
    ("ana-controller", ["analyze", "--controller", "mpc"], "invalid choice: 'mpc'"),
    ("ana-gains-missing", ["analyze", "--gains", "{d}/missing.toml"], "not found"),
    ("ana-gains-malformed", ["analyze", "--gains", "{d}/malformed.toml"], "not valid TOML"),
    ("ana-gains-unknown-key", ["analyze", "--gains", "{d}/unknown_key.toml"], "unknown key(s) 'ki'"),
    ("ana-gains-wrong-type", ["analyze", "--gains", "{d}/wrong_type.toml"], "must be a number"),
    ("ana-gains-nan", ["analyze", "--gains", "{d}/nan_gain.toml"], "kd2 must be finite"),
    ("ana-gains-flr-short", ["analyze", "--controller", "fuzzy-fuzzy", "--gains", "{d}/flr_short.toml"], "pair"),
    ("ana-gains-directory", ["analyze", "--gains", "{d}"], "is a directory"),
    ("ana-set-point-nan", ["analyze", "--set-point", "nan"], "--set-point must be finite"),
    ("ana-set-point-overflow", ["analyze", "--set-point", "1e400"], "--set-point must be finite"),
    ("ana-set-point-text", ["analyze", "--set-point", "one"], "invalid float value: 'one'"),
    ("ana-single-kp0", ["analyze", "--controller", "single-pd", "--gains", "{d}/single_kp0.toml"], "kp > 0"),
    ("ana-fuzzy-needs-flr", ["analyze", "--controller", "pd-fuzzy", "--gains", "{d}/pdpd.toml"], "needs flr2"),
    ("ana-unknown-option", ["analyze", "--output", "{d}/x"], "unrecognized arguments"),
    # ---- reproduce (all rejected before any tuning starts)
    ("rep-seed-negative", ["reproduce", "--output", "{d}/res", "--seed", "-1"], "--seed"),
    ("rep-seed-too-large", ["reproduce", "--output", "{d}/res", "--seed", str(2**63)], "2**63 - 1"),
    ("rep-budget-zero", ["reproduce", "--output", "{d}/res", "--budget", "0"], "budget must be a positive integer"),
    ("rep-budget-negative", ["reproduce", "--output", "{d}/res", "--budget", "-5"], "budget"),
    ("rep-eval-seeds-zero", ["reproduce", "--output", "{d}/res", "--eval-seeds", "0"], "eval_seeds"),
    ("rep-output-is-file", ["reproduce", "--output", "{d}/keep.txt"], "not a directory"),
    ("rep-output-under-file", ["reproduce", "--output", "{d}/keep.txt/res"], "cannot write to output directory"),
    ("rep-tuning-disturbance", ["reproduce", "--output", "{d}/res", "--tuning-disturbance", "gauss"],
     "invalid choice: 'gauss'"),
    ("rep-budget-text", ["reproduce", "--output", "{d}/res", "--budget", "many"], "invalid int value"),
    # ---- tune: names and values
    ("tune-unknown-tuner", ["tune", "--controller", "pd-pd", "--study", "{d}/new.db", "--tuner", "gridsearch"],
     "unknown tuner 'gridsearch'; choose one of"),
    ("tune-unknown-controller", ["tune", "--controller", "pid", "--study", "{d}/new.db"], "invalid choice: 'pid'"),
    ("tune-no-study", ["tune", "--controller", "pd-pd"], "required: --study"),
    ("tune-no-controller", ["tune", "--study", "{d}/new.db"], "required: --controller"),
    ("tune-budget-zero", ["tune", "--controller", "pd-pd", "--study", "{d}/new.db", "--budget", "0"],
     "budget must be a positive integer"),
    ("tune-budget-negative", ["tune", "--controller", "pd-pd", "--study", "{d}/new.db", "--budget", "-3"],
     "budget must be a positive integer"),
    ("tune-budget-text", ["tune", "--controller", "pd-pd", "--study", "{d}/new.db", "--budget", "ten"],
     "invalid int value: 'ten'"),
    ("tune-budget-huge", ["tune", "--controller", "pd-pd", "--study", "{d}/new.db", "--budget", str(10**20)],
     "budget must be at most 10000000"),
    ("tune-repeats-huge", ["tune", "--controller", "pd-pd", "--study", "{d}/new.db", "--repeats", "100000"],
     "repeats must be at most 10000"),
    ("tune-study-empty", ["tune", "--controller", "pd-pd", "--study", ""], "argument --study: needs a non-empty path"),
    ("tune-export-empty", ["tune", "--controller", "pd-pd", "--study", "{d}/new.db", "--export", " "],
     "argument --export: needs a non-empty path"),
    ("rep-output-empty", ["reproduce", "--output", ""], "argument --output: needs a non-empty path"),
    ("rep-budget-huge", ["reproduce", "--output", "{d}/res", "--budget", str(10**8)], "budget must be at most"),
    ("sim-output-empty", ["simulate", "--output", ""], "argument --output: needs a non-empty path"),
    ("sim-gains-empty", ["simulate", "--gains", ""], "argument --gains: needs a non-empty path"),
    ("tune-seed-negative", ["tune", "--controller", "pd-pd", "--study", "{d}/new.db", "--seed", "-1"],
     "[0, 2**63 - 1]"),
    ("tune-seed-too-large", ["tune", "--controller", "pd-pd", "--study", "{d}/new.db", "--seed", str(2**63)],
     "[0, 2**63 - 1]"),
    ("tune-repeats-zero", ["tune", "--controller", "pd-pd", "--study", "{d}/new.db", "--repeats", "0"],
     "repeats must be a positive integer"),
    ("tune-penalty-nan", ["tune", "--controller", "pd-pd", "--study", "{d}/new.db", "--penalty", "nan"],
     "penalty must be finite"),
    ("tune-penalty-negative", ["tune", "--controller", "pd-pd", "--study", "{d}/new.db", "--penalty", "-1"],
     "penalty must be positive"),
    ("tune-amplitude-inf", ["tune", "--controller", "pd-pd", "--study", "{d}/new.db", "--disturbance", "uniform",
                            "--amplitude", "inf"], "amplitude must be finite"),
    ("tune-tuner-option-unknown", ["tune", "--controller", "pd-pd", "--study", "{d}/new.db",
                                   "--tuner-option", "foo=1"], "unknown option(s) foo"),
    ("tune-tuner-option-malformed", ["tune", "--controller", "pd-pd", "--study", "{d}/new.db",
                                     "--tuner-option", "kappa"], "KEY=VALUE"),
    ("tune-export-directory", ["tune", "--controller", "pd-pd", "--study", "{d}/new.db", "--export", "{d}/adir"],
     "is a directory"),
    ("tune-gains-out-directory", ["tune", "--controller", "pd-pd", "--study", "{d}/new.db",
                                  "--gains-out", "{d}/adir"], "is a directory"),
    # ---- tune: search-space and gains files
    ("tune-space-missing", ["tune", "--controller", "pd-pd", "--study", "{d}/new.db", "--space", "{d}/no.toml"],
     "search-space file"),
    ("tune-space-malformed", ["tune", "--controller", "pd-pd", "--study", "{d}/new.db",
                              "--space", "{d}/malformed.toml"], "not valid TOML"),
    ("tune-space-reversed", ["tune", "--controller", "pd-pd", "--study", "{d}/new.db",
                             "--space", "{d}/space_reversed.toml"], "lower < upper"),
    ("tune-space-unknown", ["tune", "--controller", "pd-pd", "--study", "{d}/new.db",
                            "--space", "{d}/space_unknown.toml"], "unknown parameter(s) 'ki'"),
    ("tune-space-unused", ["tune", "--controller", "pd-pd", "--study", "{d}/new.db",
                           "--space", "{d}/space_unused.toml"], "not used by controller 'pd-pd'"),
    ("tune-space-nan", ["tune", "--controller", "pd-pd", "--study", "{d}/new.db", "--space", "{d}/space_nan.toml"],
     "must be finite"),
    ("tune-space-all-fixed", ["tune", "--controller", "pd-pd", "--study", "{d}/new.db",
                              "--space", "{d}/space_all_fixed.toml"], "no free parameter"),
    ("tune-space-top-level", ["tune", "--controller", "pd-pd", "--study", "{d}/new.db",
                              "--space", "{d}/space_top_level.toml"], "unknown key(s) 'kp1'"),
    ("tune-fix-gains-missing", ["tune", "--controller", "fuzzy-fuzzy", "--study", "{d}/new.db",
                                "--fix-gains", "{d}/no.toml"], "not found"),
    ("tune-fix-gains-single-pd", ["tune", "--controller", "single-pd", "--study", "{d}/new.db",
                                  "--fix-gains", "paper"], "single-pd has none"),
    # ---- tune: study files (the existing study must stay byte-identical)
    ("tune-study-directory", ["tune", "--controller", "pd-pd", "--study", "{d}/adir"], "is a directory"),
    ("tune-study-parent-missing", ["tune", "--controller", "pd-pd", "--study", "{d}/nodir/s.db"], "does not exist"),
    ("tune-study-parent-is-file", ["tune", "--controller", "pd-pd", "--study", "{d}/keep.txt/s.db"],
     "does not exist"),
    ("tune-study-text", ["tune", "--controller", "pd-pd", "--study", "{d}/not_a_study.db"],
     "is not a flexjoint study"),
    ("tune-study-truncated", ["tune", "--controller", "pd-pd", "--study", "{d}/truncated.db"],
     "is not a flexjoint study"),
    ("tune-study-gains-file", ["tune", "--controller", "pd-pd", "--study", "{d}/pdpd.toml"],
     "is not a flexjoint study"),
    ("tune-study-other-controller", ["tune", "--controller", "fuzzy-fuzzy", "--study", "{d}/study.db", *PAPER,
                                     "--budget", "4"], "another controller ('pd-pd', not 'fuzzy-fuzzy')"),
    ("tune-study-other-seed", ["tune", "--controller", "pd-pd", "--study", "{d}/study.db", *PAPER, "--budget", "4",
                               "--seed", "1"], "another seed (0, not 1)"),
    ("tune-study-other-tuner", ["tune", "--controller", "pd-pd", "--study", "{d}/study.db", *PAPER, "--budget", "4",
                                "--tuner", "random"], "another tuner"),
    ("tune-study-other-space", ["tune", "--controller", "pd-pd", "--study", "{d}/study.db", *PAPER, "--budget", "4",
                                "--space", "{d}/good_space.toml"], "another search space"),
    ("tune-study-other-objective", ["tune", "--controller", "pd-pd", "--study", "{d}/study.db", *PAPER, "--budget", "4",
                                    "--disturbance", "uniform"], "another objective settings"),
    ("tune-study-other-repeats", ["tune", "--controller", "pd-pd", "--study", "{d}/study.db", *PAPER, "--budget", "4",
                                  "--repeats", "2"], "repeats"),
    ("tune-study-other-options", ["tune", "--controller", "pd-pd", "--study", "{d}/study.db", *PAPER, "--budget", "4",
                                  "--tuner-option", "kappa=1.0"], "another tuner options"),
    ("tune-study-missing-episode", ["tune", "--controller", "pd-pd", "--study", "{d}/gap.db", *PAPER, "--budget", "4"],
     "missing episode 2"),
    ("tune-study-damaged-params", ["tune", "--controller", "pd-pd", "--study", "{d}/junk.db", *PAPER, "--budget", "4"],
     "damaged trials"),
    ("tune-study-damaged-definition", ["tune", "--controller", "pd-pd", "--study", "{d}/definition.db", *PAPER,
                                       "--budget", "4"], "damaged study definition"),
    ("tune-study-future-schema", ["tune", "--controller", "pd-pd", "--study", "{d}/schema.db", *PAPER, "--budget", "4"],
     "schema 99"),
    ("tune-study-corrupt-page", ["tune", "--controller", "pd-pd", "--study", "{d}/corrupt.db", *PAPER, "--budget", "4"],
     "malformed"),
    # found by this corpus and fixed since
    ("sim-gains-huge-int", ["simulate", "--controller", "pd-pd", "--gains", "{d}/huge_int.toml"], "kp1"),
    ("sim-gains-flr-table", ["simulate", "--controller", "fuzzy-fuzzy", "--gains", "{d}/flr_table.toml"], "pair"),
    ("sim-dt-tiny", ["simulate", "--dt", "1e-300"], "dt"),
    ("sim-duration-huge", ["simulate", "--duration", "1e300"], "duration"),
    ("sim-seed-huge", ["simulate", "--seed", "1" + "0" * 30], "[0, 2**63 - 1]"),
    ("sim-bad-seed-no-output-dir", ["simulate", "--seed", "-4", "--output", "{d}/new_run"], "seed"),
    ("tune-export-dir-missing", ["tune", "--controller", "pd-pd", "--study", "{d}/new.db", "--budget", "1",
                                 "--no-progress", "--export", "{d}/nodir/e.csv"], "--export"),
    ("tune-gains-out-dir-missing", ["tune", "--controller", "pd-pd", "--study", "{d}/good.db", *PAPER, "--budget", "3",
                                    "--space", "{d}/good_space.toml", "--no-progress",
                                    "--gains-out", "{d}/nodir/g.toml"], "--gains-out"),
    ("tune-space-table-pair", ["tune", "--controller", "pd-pd", "--study", "{d}/new.db",
                               "--space", "{d}/space_table.toml"], "pair"),
    ("tune-space-huge-int", ["tune", "--controller", "pd-pd", "--study", "{d}/new.db",
                             "--space", "{d}/space_huge_int.toml"], "kp1"),
    ("tune-study-params-not-a-table", ["tune", "--controller", "pd-pd", "--study", "{d}/listparams.db", *PAPER,
                                       "--budget", "4"], "damaged trials"),
    ("tune-study-bad-tuner-state", ["tune", "--controller", "pd-pd", "--study", "{d}/badstate.db", *PAPER,
                                    "--budget", "5", "--no-progress"], "is damaged"),
    ("tune-study-definition-deleted", ["tune", "--controller", "pd-pd", "--study", "{d}/nodefinition.db", *PAPER,
                                       "--budget", "4"], "study"),
    ("tune-study-other-sqlite", ["tune", "--controller", "pd-pd", "--study", "{d}/other.sqlite"],
     "not a flexjoint study"),
    ("ana-gains-huge", ["analyze", "--gains", "{d}/huge_gain.toml"], "gain"),
    # ---- audit: outputs that would overwrite an input, the study or each other (refused up front)
    ("tune-export-is-study", ["tune", "--controller", "pd-pd", "--study", "{d}/study.db", *PAPER, "--budget", "4",
                              "--export", "{d}/study.db"], "is the study file; give another path"),
    ("tune-gains-out-is-study", ["tune", "--controller", "pd-pd", "--study", "{d}/study.db", *PAPER,
                                 "--budget", "4", "--gains-out", "{d}/study.db"], "is the study file"),
    ("tune-export-is-study-dotted", ["tune", "--controller", "pd-pd", "--study", "{d}/study.db", *PAPER,
                                     "--budget", "4", "--export", "{d}/adir/../study.db"], "is the study file"),
    ("tune-export-is-study-relative", ["tune", "--controller", "pd-pd", "--study", "study.db", *PAPER,
                                       "--budget", "4", "--export", "{d}/study.db"], "is the study file"),
    ("tune-export-is-study-via-link", ["tune", "--controller", "pd-pd", "--study", "{d}/study.db", *PAPER,
                                       "--budget", "4", "--export", "{d}/study-link.db"], "is the study file"),
    ("tune-export-is-study-hard-link", ["tune", "--controller", "pd-pd", "--study", "{d}/study.db", *PAPER,
                                        "--budget", "4", "--export", "{d}/study-hard.db"], "is the study file"),
    ("tune-export-is-study-wal", ["tune", "--controller", "pd-pd", "--study", "{d}/new.db",
                                  "--export", "{d}/new.db-wal"], "is the study's -wal file; give another path"),
    ("tune-gains-out-is-study-shm", ["tune", "--controller", "pd-pd", "--study", "{d}/new.db",
                                     "--gains-out", "{d}/new.db-shm"], "is the study's -shm file"),
    ("tune-gains-out-is-study-lock", ["tune", "--controller", "pd-pd", "--study", "{d}/new.db",
                                      "--gains-out", "{d}/new.db.lock"], "is the study's lock file"),
    ("tune-export-is-linked-study-wal", ["tune", "--controller", "pd-pd", "--study", "{d}/study-link.db", *PAPER,
                                         "--budget", "4", "--export", "{d}/study.db-wal"], "-wal file"),
    ("tune-export-is-space", ["tune", "--controller", "pd-pd", "--study", "{d}/new.db", "--space",
                              "{d}/good_space.toml", "--export", "{d}/good_space.toml"],
     "--export '{d}/good_space.toml' is the --space input file; give another path"),
    ("tune-gains-out-is-space-via-link", ["tune", "--controller", "pd-pd", "--study", "{d}/new.db", "--space",
                                          "{d}/good_space.toml", "--gains-out", "{d}/space-link.toml"],
     "is the --space input file"),
    ("tune-gains-out-is-fix-gains", ["tune", "--controller", "fuzzy-fuzzy", "--study", "{d}/new.db", "--fix-gains",
                                     "{d}/pdpd.toml", "--gains-out", "{d}/pdpd.toml"],
     "is the --fix-gains input file"),
    ("tune-export-is-plant", ["tune", "--controller", "pd-pd", "--study", "{d}/new.db", "--plant",
                              "{d}/plant_unknown.toml", "--export", "{d}/plant_unknown.toml"],
     "is the --plant input file"),
    ("tune-export-is-gains-out", ["tune", "--controller", "pd-pd", "--study", "{d}/new.db", "--export",
                                  "{d}/out.txt", "--gains-out", "{d}/adir/../out.txt"],
     "--export and --gains-out are the same file"),
    ("tune-export-timing-needs-export", ["tune", "--controller", "pd-pd", "--study", "{d}/new.db",
                                         "--export-timing"], "--export-timing adds columns to the --export file"),
    # ---- audit: study paths and lock files that must not be followed, truncated or adopted
    ("tune-study-empty-file", ["tune", "--controller", "pd-pd", "--study", "{d}/empty.db"],
     "study file '{d}/empty.db' exists but is empty, not a flexjoint study; delete it or choose another --study path"),
    ("tune-study-link-to-empty-file", ["tune", "--controller", "pd-pd", "--study", "{d}/empty-link.db"],
     "exists but is empty"),
    ("tune-study-link-to-text", ["tune", "--controller", "pd-pd", "--study", "{d}/text-link.db"],
     "is not a flexjoint study"),
    ("tune-study-dangling-link", ["tune", "--controller", "pd-pd", "--study", "{d}/dangling.db"],
     "is a symbolic link to a missing file ('missing-target.db'); remove the link or choose another --study path"),
    ("tune-study-lock-is-a-link", ["tune", "--controller", "pd-pd", "--study", "{d}/linked.db"],
     "cannot create lock file '{d}/linked.db.lock': it is a symbolic link"),
    ("tune-study-lock-is-a-directory", ["tune", "--controller", "pd-pd", "--study", "{d}/dirlock.db"],
     "cannot create lock file '{d}/dirlock.db.lock': Is a directory; remove it or choose another --study path"),
    # ---- audit: messages that name the fix
    ("sim-output-under-file-fix", ["simulate", "--output", "{d}/keep.txt/run"],
     "Not a directory; choose another --output directory"),
    ("rep-output-under-file-fix", ["reproduce", "--output", "{d}/keep.txt/res"],
     "Not a directory; choose another --output directory"),
    ("sim-gains-flr2-inf", ["simulate", "--controller", "fuzzy-fuzzy", "--gains", "{d}/flr_inf.toml"],
     "flr2 bound kp[1] must be finite, got inf; give kp in [flr2] as two finite numbers [l, u]"),
    ("ana-gains-flr1-nan", ["analyze", "--controller", "fuzzy-fuzzy", "--gains", "{d}/flr_nan.toml"],
     "flr1 bound kd[0] must be finite"),
    ("tune-fix-gains-flr-ignored-but-checked", ["tune", "--controller", "pd-fuzzy", "--study", "{d}/new.db",
                                                "--fix-gains", "{d}/flr_inf.toml"], "flr2 bound kp[1]"),
    # ---- top level
    ("top-unknown-command", ["optimize"], "invalid choice: 'optimize'"),
    ("top-no-command", [], "required"),
]


def _snapshot(root: Path) -> dict[str, bytes | None]:
    """Every path under ``root`` with its bytes (``None`` for directories, the target for links)."""
    out: dict[str, bytes | None] = {}
    for p in sorted(root.rglob("*")):
        rel = str(p.relative_to(root))
        if p.is_symlink():  # the link itself (a link replaced by a file is a change)
            out[rel] = b"symlink -> " + os.fsencode(os.readlink(p))
        else:
            out[rel] = None if p.is_dir() else p.read_bytes()
    return out


def _quiet_main(argv: list[str]) -> int:
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
        return main(argv)


def _edit(src: Path, dst: Path, *sql: str) -> None:
    shutil.copy(src, dst)
    conn = sqlite3.connect(dst)
    try:
        for stmt in sql:
            conn.execute(stmt)
        conn.commit()
    finally:
        conn.close()


@pytest.fixture(scope="module")
def study_files(tmp_path_factory: pytest.TempPathFactory) -> dict[str, bytes]:
    """Study files for the corpus: two real studies and damaged or foreign variants."""
    d = tmp_path_factory.mktemp("studies")
    (d / "good_space.toml").write_text(str(FILES["good_space.toml"]), encoding="utf-8")
    study = d / "study.db"
    assert _quiet_main(["tune", "--controller", "pd-pd", "--budget", "4", "--study", str(study), *PAPER,
                        "--no-progress"]) == 0
    assert _quiet_main(["tune", "--controller", "pd-pd", "--budget", "3", "--study", str(d / "good.db"), *PAPER,
                        "--space", str(d / "good_space.toml"), "--no-progress"]) == 0
    _edit(study, d / "gap.db", "DELETE FROM trials WHERE idx = 2")
    _edit(study, d / "junk.db", "UPDATE trials SET params = '{junk' WHERE idx = 1")
    _edit(study, d / "listparams.db", "UPDATE trials SET params = '[1, 2]' WHERE idx = 1")
    _edit(study, d / "definition.db", "UPDATE study SET space = '[['")
    _edit(study, d / "schema.db", "UPDATE study SET schema_version = 99")
    # budget 5 stored: resuming it replays the (damaged) snapshot without changing the file first
    _edit(study, d / "badstate.db", "UPDATE trials SET tuner_state = '{\"x\": 1}' WHERE idx = 3",
          "UPDATE study SET budget = 5")
    _edit(study, d / "nodefinition.db", "DELETE FROM study")
    conn = sqlite3.connect(d / "other.sqlite")
    conn.execute("CREATE TABLE results (name TEXT, value REAL)")
    conn.commit()
    conn.close()
    raw = bytearray(study.read_bytes())
    page = int.from_bytes(raw[16:18], "big")
    raw[page:2 * page] = bytes(range(256)) * (page // 256)  # page 2: the study table
    (d / "corrupt.db").write_bytes(bytes(raw))
    names = ["study.db", "good.db", "gap.db", "junk.db", "listparams.db", "definition.db", "schema.db",
             "badstate.db", "nodefinition.db", "other.sqlite", "corrupt.db"]
    for n in names:
        assert not (d / f"{n}-wal").exists()
    return {n: (d / n).read_bytes() for n in names}


@pytest.fixture
def scratch(tmp_path: Path, monkeypatch: pytest.MonkeyPatch, study_files: dict[str, bytes]) -> Path:
    """A scratch directory with the corpus files, also the working directory."""
    for d in DIRS:
        (tmp_path / d).mkdir(parents=True, exist_ok=True)
    for name, content in {**FILES, **study_files}.items():
        path = tmp_path / name
        if isinstance(content, bytes):
            path.write_bytes(content)
        else:
            path.write_text(content, encoding="utf-8")
    for name, target in LINKS.items():
        (tmp_path / name).symlink_to(target)
    for name, target in HARDLINKS.items():
        os.link(tmp_path / target, tmp_path / name)
    monkeypatch.chdir(tmp_path)
    return tmp_path


def _fill(argv: list[str], d: Path) -> list[str]:
    return [a.replace("{d}", str(d)) for a in argv]


def check_bad(argv: list[str], needle: str, root: Path, capsys: pytest.CaptureFixture[str]) -> str:
    """Run ``main(argv)`` and check the bad-input contract; return the error line."""
    before = _snapshot(root)
    rc = main(argv)
    captured = capsys.readouterr()
    assert rc == 2, (rc, captured.err)
    assert captured.out == ""
    err = captured.err
    assert err.endswith("\n") and err.count("\n") == 1, err
    assert err.startswith("flexjoint: error: ")
    assert "Traceback" not in err
    assert needle in err, err
    assert _snapshot(root) == before, "a failed command wrote or changed files"
    return err


@pytest.mark.filterwarnings("ignore::RuntimeWarning")
@pytest.mark.parametrize(("case", "argv", "needle"), CASES, ids=[c[0] for c in CASES])
def test_bad_input(case: str, argv: list[str], needle: str, scratch: Path,
                   capsys: pytest.CaptureFixture[str]) -> None:
    check_bad(_fill(argv, scratch), needle.replace("{d}", str(scratch)), scratch, capsys)


def test_corpus_is_large_enough() -> None:
    commands = {c[1][0] for c in CASES if c[1]}
    assert {"simulate", "analyze", "tune", "reproduce"} <= commands
    assert len(CASES) >= 30


@pytest.mark.skipif(IS_ROOT, reason="root can read and write regardless of permissions")
def test_unreadable_gains_and_unwritable_output(scratch: Path, capsys: pytest.CaptureFixture[str]) -> None:
    locked = scratch / "locked.toml"
    locked.write_text(PDPD, encoding="utf-8")
    locked.chmod(0)
    ro = scratch / "readonly"
    ro.mkdir()
    ro.chmod(0o555)
    try:
        check_bad(["simulate", "--controller", "pd-pd", "--gains", str(locked)], "cannot read gains file",
                  scratch / "adir", capsys)
        check_bad(["simulate", "--output", str(ro / "run")], "cannot write to output directory",
                  scratch / "adir", capsys)
        check_bad(["simulate", "--output", str(ro)], "cannot write to output directory", scratch / "adir", capsys)
        assert list(ro.iterdir()) == []
    finally:
        locked.chmod(0o644)
        ro.chmod(0o755)


def test_bad_input_has_no_side_effect_on_existing_output(scratch: Path,
                                                         capsys: pytest.CaptureFixture[str]) -> None:
    """A failing simulate into an existing output directory leaves its files untouched."""
    out = scratch / "adir"
    (out / "trajectory.csv").write_text("old results\n", encoding="utf-8")
    check_bad(["simulate", "--gains", str(scratch / "unknown_key.toml"), "--output", str(out)], "'ki'",
              scratch, capsys)
    assert (out / "trajectory.csv").read_text(encoding="utf-8") == "old results\n"


# ------------------------------------------------------------------ real subprocesses

def _run(args: list[str], cwd: Path) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, "PYTHONPATH": str(SRC)}
    return subprocess.run([sys.executable, "-m", "flexjoint", *args], capture_output=True, text=True, env=env,
                          cwd=cwd, check=False, timeout=300)


SUBPROCESS_CASES = [
    (["analyze", "--gains", "{d}/unknown_key.toml"], "unknown key(s) 'ki'"),
    (["tune", "--controller", "fuzzy-fuzzy", "--study", "{d}/study.db", *PAPER, "--budget", "4"], "another controller"),
    (["reproduce", "--output", "{d}/keep.txt"], "not a directory"),
]


@pytest.mark.parametrize(("argv", "needle"), SUBPROCESS_CASES, ids=[c[0][0] for c in SUBPROCESS_CASES])
def test_bad_input_subprocess(argv: list[str], needle: str, scratch: Path) -> None:
    before = _snapshot(scratch)
    res = _run(_fill(argv, scratch), scratch)
    assert res.returncode == 2, res.stderr
    assert res.stdout == ""
    assert res.stderr.count("\n") == 1 and res.stderr.startswith("flexjoint: error: "), res.stderr
    assert needle in res.stderr and "Traceback" not in res.stderr
    assert _snapshot(scratch) == before


# ------------------------------------------------------------------ paths: only what the user named

def test_simulate_writes_only_inside_the_named_output(scratch: Path, capsys: pytest.CaptureFixture[str]) -> None:
    before = _snapshot(scratch)
    out = scratch / "adir" / "run"
    assert main(["simulate", "--controller", "pd-pd", "--output", str(out), "--json"]) == 0
    capsys.readouterr()
    after = _snapshot(scratch)
    new = sorted(set(after) - set(before))
    assert new and all(n == "adir/run" or n.startswith("adir/run/") for n in new), new
    assert {k: v for k, v in after.items() if k in before} == before


def test_analyze_writes_nothing(scratch: Path, capsys: pytest.CaptureFixture[str]) -> None:
    before = _snapshot(scratch)
    assert main(["analyze", "--gains", str(scratch / "fuzzy.toml"), "--controller", "fuzzy-fuzzy", "--json"]) == 0
    assert capsys.readouterr().out.startswith("{")
    assert _snapshot(scratch) == before


def test_simulate_does_not_follow_symlinks_out_of_the_output(scratch: Path,
                                                             capsys: pytest.CaptureFixture[str]) -> None:
    out = scratch / "adir"
    victim = scratch / "keep.txt"
    (out / "trajectory.csv").symlink_to(victim)
    main(["simulate", "--controller", "pd-pd", "--output", str(out), "--json"])
    capsys.readouterr()
    assert victim.read_text(encoding="utf-8") == "keep me\n"


@pytest.mark.slow
def test_reproduce_into_a_folder_with_foreign_studies(scratch: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """``reproduce --output DIR`` where DIR holds a study made with other settings: exit 2, study untouched."""
    out = scratch / "results"
    studies = out / "studies" / "paper"
    studies.mkdir(parents=True)
    foreign = studies / "stage1_pd-pd.sqlite"
    shutil.copy(scratch / "study.db", foreign)
    before = foreign.read_bytes()
    rc = main(["reproduce", "--quick", "--output", str(out), "--no-progress"])
    cap = capsys.readouterr()
    assert rc == 2
    last = cap.err.strip().splitlines()[-1]
    assert last.startswith("flexjoint: error: ") and "stage1_pd-pd.sqlite" in last
    # reproduce has no --study option: the fix it names is its own --output
    assert "another --output directory" in last and "--study" not in last
    assert "Traceback" not in cap.err
    assert foreign.read_bytes() == before


# ------------------------------------------------------------------ audit: links, outputs, silent no-ops

#: What ``reproduce --output DIR`` writes in DIR (entries, glob patterns, ``/`` = sub-directory).
REPRODUCE_WRITES = ("*.csv", "*.png", "*.svg", "report.md", "results.json", "studies/")


class _StopAfterPrepare(Exception):
    pass


def test_reproduce_replaces_symlinks_instead_of_following_them(scratch: Path,
                                                               monkeypatch: pytest.MonkeyPatch) -> None:
    """Links at the files reproduce writes (and in ``studies/``) are removed, never followed.

    The run is stopped right after the output directory is prepared (the full run is
    slow; ``test_reliability_faults.py::test_reproduce_quick_is_deterministic`` checks
    that everything reproduce writes is covered by :data:`REPRODUCE_WRITES`).
    """
    import flexjoint.cli
    import flexjoint.experiments as ex

    out = scratch / "results"
    (out / "studies" / "paper").mkdir(parents=True)
    outside = scratch / "adir"
    victims = {}
    for name in ("results.json", "report.md", "tuned_values.csv", "step_x1.png", "step_x1.svg",
                 "studies/paper/stage1_pd-pd.sqlite", "studies/paper/stage1_pd-pd.sqlite.lock"):
        victim = outside / name.replace("/", "_")
        victim.write_text(f"victim {name}\n", encoding="utf-8")
        victims[victim] = victim.read_bytes()
        (out / name).symlink_to(victim)
    (out / "studies" / "de").symlink_to(outside / "inner", target_is_directory=True)
    (out / "notes.txt").symlink_to(scratch / "keep.txt")  # not written by reproduce: kept
    seen: list[tuple[str, ...]] = []
    real_prepare = flexjoint.cli.prepare_output_dir

    def prepare(path: Path, files: tuple[str, ...] = ()) -> Path:
        seen.append(tuple(files))
        return real_prepare(path, files)

    def stop(*args: object, **kwargs: object) -> None:
        raise _StopAfterPrepare

    monkeypatch.setattr(flexjoint.cli, "prepare_output_dir", prepare)
    monkeypatch.setattr(ex, "_tune", stop)
    with pytest.raises(_StopAfterPrepare):
        ex.reproduce(ex.ReproduceOptions(output=out, quick=True, progress=False))
    assert seen == [REPRODUCE_WRITES]
    links = sorted(str(p.relative_to(out)) for p in out.rglob("*") if p.is_symlink())
    assert links == ["notes.txt"]
    for victim, data in victims.items():
        assert victim.read_bytes() == data
    assert list((outside / "inner").iterdir()) == []


def test_prepare_output_dir_removes_only_links(scratch: Path) -> None:
    from flexjoint.cli import prepare_output_dir

    out = scratch / "adir"
    (out / "a.csv").symlink_to(scratch / "keep.txt")
    (out / "b.csv").write_text("mine\n", encoding="utf-8")
    (out / "sub").mkdir()
    (out / "sub" / "x.db").symlink_to(scratch / "keep.txt")
    (out / "sub" / "y.db").write_text("y\n", encoding="utf-8")
    prepare_output_dir(out, ("*.csv", "sub/"))
    assert not (out / "a.csv").exists() and not (out / "sub" / "x.db").exists()
    assert (out / "b.csv").read_text(encoding="utf-8") == "mine\n"
    assert (out / "sub" / "y.db").read_text(encoding="utf-8") == "y\n"
    assert (scratch / "keep.txt").read_text(encoding="utf-8") == "keep me\n"


def test_tune_follows_a_study_link_the_user_named(scratch: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """``--study LINK`` where LINK points to a study: the study behind it is resumed (documented)."""
    before = (scratch / "study.db").read_bytes()
    assert main(["tune", "--controller", "pd-pd", "--study", str(scratch / "study-link.db"), *PAPER,
                 "--budget", "5", "--no-progress", "--json"]) == 0
    out = capsys.readouterr().out
    assert '"episodes": 5' in out
    assert (scratch / "study-link.db").is_symlink()
    assert (scratch / "study.db").read_bytes() != before  # the target got the new episode
    conn = sqlite3.connect(f"file:{scratch / 'study.db'}?mode=ro", uri=True)
    try:
        assert conn.execute("SELECT COUNT(*) FROM trials").fetchone()[0] == 5
    finally:
        conn.close()
    leftovers = [p.name for p in scratch.iterdir()
                 if p.name.endswith((".lock", ".new")) and p.is_file() and not p.is_symlink()]
    assert leftovers == []


def test_gains_out_not_written_says_why(scratch: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """No episode finished without diverging: exit 0 (the study is valid), one stderr line, no file."""
    space = scratch / "diverging.toml"
    space.write_text("[bounds]\nkp1 = [1e6, 1e7]\n", encoding="utf-8")
    gains = scratch / "best.toml"
    rc = main(["tune", "--controller", "pd-pd", "--study", str(scratch / "div.db"), "--tuner", "random",
               "--budget", "2", "--space", str(space), "--no-progress", "--json", "--gains-out", str(gains)])
    cap = capsys.readouterr()
    assert rc == 0
    assert json.loads(cap.out)["best_cost"] is None
    assert cap.err.count("\n") == 1, cap.err
    assert f"--gains-out {str(gains)!r} not written" in cap.err
    assert "no episode finished without diverging (all 2 episodes diverged)" in cap.err
    assert not gains.exists()
