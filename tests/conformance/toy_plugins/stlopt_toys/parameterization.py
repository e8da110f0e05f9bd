"""Polar coordinates: the task's (r, theta) give a simulator's (a, b) = r (cos, sin)."""

from dataclasses import dataclass

import array_api_compat

from stlopt.tasks.parameterization import Parameterization, ParameterizationInfo


@dataclass(frozen=True)
class Polar(Parameterization):
    kind = "toy-polar"
    scale: float = 1.0

    def inputs(self):
        return ("r", "theta")

    def outputs(self, param_names):
        return ("a", "b")

    def describe(self):
        return {"kind": self.kind, "scale": self.scale}

    @classmethod
    def from_table(cls, table, param_names):
        return cls(scale=float(table.get("scale", 1.0)))

    def __call__(self, params, param_names):
        xp = array_api_compat.array_namespace(params)
        r = params[..., list(param_names).index("r")] * self.scale
        theta = params[..., list(param_names).index("theta")]
        return xp.stack([r * xp.cos(theta), r * xp.sin(theta)], axis=-1)


INFO = ParameterizationInfo("toy-polar", Polar, "polar coordinates (r, theta) -> (a, b)",
                            feeds="parameters", example={"scale": 2.0})
