"""x(t) = a + b t: two parameters in, one channel out, batched, with optional noise."""

import numpy as np

import stlopt
from stlopt.envs import EnvInfo, number


class Line:
    channels = ("x",)

    def __init__(self, *, duration: float = 2.0, noise: float = 0.0, bounds=None) -> None:
        self.duration, self.noise, self.bounds = duration, noise, dict(bounds or {})

    def _x(self, params, seed):
        params = np.asarray(params, dtype=float)
        t = np.arange(round(self.duration * 10) + 1) / 10
        x = params[..., :1] + params[..., 1:2] * t
        if self.noise:
            x = x + self.noise * np.random.default_rng(seed).normal(size=x.shape)
        return x

    def run(self, params, seed=None):
        return stlopt.Trace.from_arrays(dt=0.1, x=self._x(params, seed), bounds=self.bounds)

    def run_batch(self, params, seed=None):
        return stlopt.Trace.from_arrays(dt=0.1, x=self._x(params, seed), bounds=self.bounds)


INFO = EnvInfo("toy-line", Line, "a straight line x = a + b t", channels=("x",), n_params=2,
               settings=(number("duration", 2.0, lambda v: v > 0,
                                "a finite number of seconds > 0", "episode length"),
                         number("noise", 0.0, lambda v: v >= 0, "a finite number >= 0",
                                "std of additive noise")),
               batched=True)
