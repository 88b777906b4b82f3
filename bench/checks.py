"""Benchmark: the cost of the physics checks (solver/checks.py) that every build pays.

``python -m bench.checks`` times, in this process, ``build_model`` of the paper preset
(which runs ``check_physics`` via the params and ``check_model``), ``discretize`` at 1 kHz
(which runs ``check_discrete``), and the two checks alone; it prints their ratio to the
build (the checks are a fraction of what a node restart or a sweep case pays anyway).
"""

from __future__ import annotations

import time
import warnings

from flexride_ros.solver.checks import check_discrete, check_model, check_physics


def _best(func, repeat: int = 30) -> float:
    best = float("inf")
    for _ in range(repeat):
        t = time.perf_counter()
        func()
        best = min(best, time.perf_counter() - t)
    return best


def main() -> None:
    warnings.simplefilter("ignore", RuntimeWarning)
    from flexride_ros.config import load_preset
    from flexride_ros.solver.discrete import discretize
    from flexride_ros.solver.model import build_model

    params = load_preset("paper")
    model = build_model(params)
    dm = discretize(model, 1e-3)
    rows = [
        ("build_model (paper preset, checks included)", _best(lambda: build_model(params))),
        ("discretize at 1 kHz (check included)", _best(lambda: discretize(model, 1e-3))),
        ("check_physics", _best(lambda: check_physics(params))),
        ("check_model (poles)", _best(lambda: check_model(model))),
        ("check_discrete", _best(lambda: check_discrete(dm))),
    ]
    build = rows[0][1] + rows[1][1]
    print(f"{'step':<46} {'best of 30 (ms)':>16} {'of build+discretize':>20}")
    for name, t in rows:
        print(f"{name:<46} {t * 1e3:>16.3f} {t / build:>19.1%}")


if __name__ == "__main__":
    main()
