"""The detection methods, an explicit registry (``--method`` picks one at detect time).

>>> sorted(METHODS)
['kf-physics', 'ukf-mlp']
>>> get_method("ukf-mlp").adapts
True
"""

from __future__ import annotations

from dataclasses import dataclass

from vids.errors import SpecError
from vids.pipeline.kernel import KF_PHYSICS, UKF_MLP


@dataclass(frozen=True)
class Method:
    """A method: estimator + dynamics; ``code`` selects the kernel branch."""

    name: str
    code: int
    adapts: bool
    description: str


METHODS: dict[str, Method] = {
    "ukf-mlp": Method("ukf-mlp", UKF_MLP, True,
                      "unscented Kalman filter over the learned (MLP) dynamics, with online adaptation (the paper)"),
    "kf-physics": Method("kf-physics", KF_PHYSICS, False,
                         "linear Kalman filter over the physics model of paper eqs. 7-8 (the paper's baseline)"),
}
DEFAULT_METHOD = "ukf-mlp"


def get_method(name: str) -> Method:
    """The registered method ``name``; a :class:`vids.errors.SpecError` names the choices otherwise."""
    try:
        return METHODS[name]
    except KeyError:
        raise SpecError(f"unknown method {name!r}; choose one of {', '.join(METHODS)}") from None
