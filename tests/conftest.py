"""The test suite's layout and the fixtures several test files share.

Layout (kept by tests/project/test_layout.py): every test file sits in ``tests/<layer>/``, one
folder per layer of the package (``solver``, ``config``, ``recording``, ``runtime``, ``ros``,
``cli``, ``studies``, ``sweep``), or in ``tests/project/`` for the checks of the whole tree
(README, docs, import rules, architecture map, colcon build, security scan of the source).
A file goes where its subject is, the layer whose behaviour it asserts:

- a command driven through the CLI is tested with the layer that does its work
  (``flexride sweep`` in ``sweep/``, ``flexride comfort --in`` in ``studies/``, ``flexride
  simulate --road BAG`` in ``recording/``); ``cli/`` holds the tests of the CLI as such (its
  options, exit codes and error messages across commands);
- ``ros/`` holds the tests of the nodes' behaviour with real rclpy processes over DDS; a file
  that starts a node only to produce its subject's input or output stays with that subject
  (the .rrd of ``flexride run`` in ``recording/``, the params-file loader checked against rcl
  in ``config/``);
- a check that one layer imports and runs without ROS belongs to that layer.

The helpers (``support``, ``rosutil``, ``mcaputil``) stay in ``tests/`` and are importable from
every folder (``pythonpath = tests`` in setup.cfg).  Test files are imported in pytest's
default mode, so no two of them share a basename.  Fixtures here are used by name, never
imported.
"""

from __future__ import annotations

import dataclasses

import pytest


@pytest.fixture(scope="module")
def model():
    # pinned: the paper vehicle with its 2 analytical bending modes (the project defaults may
    # change)
    from flexride_ros.config import load_preset
    from flexride_ros.solver import build_model
    from flexride_ros.solver.params import ModelOptions

    return build_model(
        dataclasses.replace(
            load_preset("paper"), model=ModelOptions(flexible_modes=2, basis="analytical")
        )
    )
