"""A test FMU with Boolean and Integer ports, for the adapter, the master and the hosts.

    k       Integer, state output: the number of steps taken (k at t_k)
    late    Boolean, state output: t >= threshold
    seen    Boolean = enable              (feedthrough)
    level_seen  Integer = level           (feedthrough)
    x       Real = level + enable         (feedthrough)

Two instances a -> b (a.late -> b.enable, a.k -> b.level) give, in a Gauss-Seidel master,
b.seen(t_k) = (t_k >= threshold) and b.level_seen(t_k) = k: values a master can only get
right by carrying the Booleans and Integers as they are.
"""
import numpy as np

from components.component import Component
from components.fmi.adapter import ComponentSlave, Param, Port


class FlagsModel(Component):
    def __init__(self, threshold):
        self.threshold = threshold
        self.k = 0

    def output(self, t, inputs):
        enable, level = inputs["enable"][0], inputs["level"][0]
        return {"k": np.array([float(self.k)]), "late": np.array([float(t >= self.threshold - 1e-9)]),
                "seen": np.array([enable]), "level_seen": np.array([level]), "x": np.array([level + enable])}

    def advance(self, t, h, inputs):
        self.k += 1

    def get_state(self):
        return {"k": self.k}

    def set_state(self, state):
        self.k = int(state["k"])


class Flags(ComponentSlave):
    """Test FMU with Boolean and Integer ports (module docstring)."""
    description = "test flags: Boolean and Integer inputs and outputs"
    PARAMETERS = (Param("threshold", 0.25, "s", "time from which late is true"),)
    INPUTS = (Port("enable", ("v",), description="a flag", types="Boolean", names=("enable",)),
              Port("level", ("v",), description="a count", types="Integer", names=("level",)))
    OUTPUTS = (Port("k", ("v",), description="steps taken", types="Integer", names=("k",)),
               Port("late", ("v",), description="t >= threshold", types="Boolean", names=("late",)),
               Port("seen", ("v",), description="the enable input", types="Boolean", names=("seen",),
                    depends_on=("enable",)),
               Port("level_seen", ("v",), description="the level input", types="Integer",
                    names=("level_seen",), depends_on=("level",)),
               Port("x", ("v",), "1", "level + enable", names=("x",), depends_on=("enable", "level")))

    @staticmethod
    def build(p):
        return FlagsModel(p["threshold"])
