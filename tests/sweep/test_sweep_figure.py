"""The sweep figure names the swept vehicle: its base and its wheels (a_w with wheels is not
comparable with the tour's wheel-less numbers)."""

from __future__ import annotations

import textwrap

from flexride_ros.studies.support import pyplot
from flexride_ros.sweep.execute import run_sweep
from flexride_ros.sweep.plot import results_figure, vehicle_text
from flexride_ros.sweep.spec import parse_spec
from flexride_ros.sweep.store import read_results

SPEC = """
base: paper
fixed:
  wheels.front.mass: 40.0
  wheels.front.tyre_stiffness: 200000
  wheels.rear.mass: 40.0
  wheels.rear.tyre_stiffness: 200000
method: spectral
parameters:
  suspension.front.damping: [1500, 4000]
road: {classes: [C], speeds_mps: [20]}
metrics: [a_w, susp_travel_rms]
"""


def test_vehicle_text_names_base_and_wheels():
    spec = parse_spec(textwrap.dedent(SPEC), "s.yaml")
    assert vehicle_text(spec) == "preset paper, 40 kg wheels on 200 kN/m tyres"
    bare = parse_spec(textwrap.dedent(SPEC).replace("base: paper", "base: rig"), "b.yaml")
    assert vehicle_text(bare).startswith("preset rig, 40 kg wheels")
    no_wheels = "\n".join(ln for ln in SPEC.splitlines() if "wheels" not in ln)
    bare = parse_spec(no_wheels.replace("fixed:", ""), "n.yaml")
    assert vehicle_text(bare) == "preset paper, no wheels (road on the springs)"


def test_pareto_figure_title_names_the_vehicle(tmp_path):
    spec = parse_spec(textwrap.dedent(SPEC), str(tmp_path / "s.yaml"))
    out = tmp_path / "r.parquet"
    run_sweep(spec, out, workers=0, quiet=True)
    fig = results_figure(read_results(out), spec)
    title = fig.axes[0].get_title()
    assert "40 kg wheels on 200 kN/m tyres" in title and "preset paper" in title
    pyplot().close(fig)
