"""Space robustness of tanh-squashed predicates: bounded, sound, not scale-invariant."""

from stlopt.semantics import MetricInfo
from stlopt.semantics.base import MinMaxSemantics


class TanhSpace(MinMaxSemantics):
    name = "toy-tanh"

    def predicate(self, xp, value, ctx):
        return xp.tanh(value)


INFO = MetricInfo("toy-tanh", target=TanhSpace, summary="space robustness of tanh(predicate)",
                  source="stlopt_toys", claims={"sound": True}, laws=frozenset({"negation"}))
