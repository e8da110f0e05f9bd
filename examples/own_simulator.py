"""Your own simulator, parameters and specification, from Python: no task file.

A cart on a rail driven by a PD controller towards a set-point that steps from
``first`` to ``second`` at ``switch`` seconds. The task: be near 1.0 between 2 and 3
s, never overshoot past 1.3, and be back near 0.2 between 6 and 8 s (near: within
0.1). The optimiser
tunes the controller gains and the set-points.

    python examples/own_simulator.py          # about 30 s (Bayesian optimisation)
"""

from __future__ import annotations

import numpy as np

import stlopt

DT = 0.05


def cart(p: dict[str, float]) -> dict[str, np.ndarray]:
    """A unit mass with PD control; Euler steps of DT seconds for 10 s."""
    t = np.arange(0.0, 10.0 + DT / 2, DT)
    x, v = 0.0, 0.0
    xs = np.empty_like(t)
    for i, ti in enumerate(t):
        xs[i] = x
        target = p["first"] if ti < p["switch"] else p["second"]
        a = p["kp"] * (target - x) - p["kd"] * v
        x, v = x + DT * v, v + DT * a
    return {"t": t, "x": xs}


task = stlopt.Task(
    spec="F[2, 3] abs(x - 1) < 0.1 & G[0, 10] x < 1.3 & F[6, 8] abs(x - 0.2) < 0.1",
    parameters=[("kp", 0.5, 20.0, 1.0), ("kd", 0.1, 8.0, 0.5), ("first", 0.0, 1.5, 0.5),
                ("second", 0.0, 1.5, 0.5), ("switch", 2.0, 8.0, 5.0)],
    simulate=cart,
    channel_bounds={"x": (-0.5, 2.0)},  # for AGM, which normalises by them
)

if __name__ == "__main__":
    nominal = task.make_env().run(task.nominal)
    print("nominal: satisfied", stlopt.satisfied(task.formula, nominal),
          "space robustness", round(float(stlopt.robustness(task.formula, nominal, "space")), 4))
    result = stlopt.optimize(task, metric="space", optimizer="bo", budget=30, seed=0)
    print(f"bo + space: SR {result.success_rate:.0%}, first success at evaluation "
          f"{result.first_success}, best {result.best.value:.4f}")
    print("best parameters:", {k: round(v, 3) for k, v in result.best_params.items()})
