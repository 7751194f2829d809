import numpy as np
from components.component import Component
from components.fmi.adapter import ComponentSlave, Param, Port


SIGNS = ("plus", "minus")


class Acc(Component):
    def __init__(self, gain, sign="plus"):
        self.gain = gain if sign == "plus" else -gain; self.x = 0.0
    def output(self, t, inputs):
        u = inputs["u"][0]
        if u > 1e6: raise ValueError(f"u too big: {u}")
        return {"x": np.array([self.x]), "y": np.array([self.x + self.gain * u])}
    def advance(self, t, h, inputs):
        self.x += h * inputs["u"][0]
    def get_state(self): return {"x": self.x}
    def set_state(self, s): self.x = s["x"]


class Toy(ComponentSlave):
    """A one-state accumulator used to test the FMI layer and the master: x_dot = u, y = x + gain u."""
    description = "toy accumulator"
    PARAMETERS = (Param("gain", 2.0, "1", "feedthrough gain"),
                  Param("sign", "plus", description="sign of the feedthrough", choices=SIGNS))
    INPUTS = (Port("u", ("v",), "m/s", "rate", 0.0),)
    OUTPUTS = (Port("x", ("v",), "m", "state"), Port("y", ("v",), "m", "x + gain u", depends_on=("u",)))
    @staticmethod
    def build(p):
        if p["gain"] < 0: raise ValueError(f"gain must be >= 0, got {p['gain']}")
        return Acc(p["gain"], p["sign"])
