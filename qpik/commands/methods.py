"""The methods ``qpik run`` accepts: qpik's own and the baselines (:mod:`baselines`).

The simulator takes its methods as an argument (:func:`qpik.sim.simulate.simulate`); this is the
only place in the package that imports :mod:`baselines`, on first use, from the source checkout
(:mod:`qpik.commands.checkout`; the wheel does not install it): without one, ``qpik run`` has
qpik's own methods only.
"""

from __future__ import annotations

from ..sim.simulate import OWN_METHODS, Method
from .checkout import use_checkout


def method_registry() -> dict[str, Method]:
    """Every method by name: :data:`~qpik.sim.simulate.OWN_METHODS` and ``baselines.METHODS``."""
    methods = dict(OWN_METHODS)
    use_checkout()
    try:
        from baselines import METHODS
    except ImportError:  # no source checkout: qpik's own methods only
        return methods
    methods.update(METHODS)
    return methods


def available_methods() -> list[str]:
    """Names accepted by ``qpik run --method``."""
    return sorted(method_registry())
