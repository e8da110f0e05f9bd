"""The nominal, then a Halton sequence rotated by a seeded random shift (mod 1)."""

import numpy as np

from stlopt.optim import OptimizerInfo
from stlopt.optim.base import OptimizerBase

PRIMES = (2, 3, 5, 7, 11, 13, 17, 19, 23, 29, 31, 37)


def halton(i, dim):
    out = []
    for base in PRIMES[:dim]:
        f, r, n = 1.0, 0.0, i
        while n:
            f /= base
            r += f * (n % base)
            n //= base
        out.append(r)
    return np.array(out)


class RotatedHalton(OptimizerBase):
    name = "toy-halton"

    def __init__(self, dim, *, seed, x0=None):
        super().__init__(dim, seed=seed, x0=x0)
        self.shift = np.random.default_rng(seed).uniform(size=dim)
        self.i = 0

    def ask(self):
        self.i += 1
        if self.i == 1 and self.x0 is not None:
            return self.x0.copy()
        return (halton(self.i, self.dim) + self.shift) % 1.0

    def tell(self, x, y, grad=None):
        pass


INFO = OptimizerInfo("toy-halton", RotatedHalton, "a seeded, rotated Halton sequence")
