"""Former name of :mod:`casgear.solve.simulation` (``simulate``, ``Solution``,
``static_state``, ...): the module was named after one of its outputs (issue
17.6).  Kept so that ``from casgear.solve.poincare import ...`` keeps working;
new code imports :mod:`casgear.solve.simulation` (or :mod:`casgear.solve`)."""
from casgear.solve import simulation as _simulation

__all__ = list(_simulation.__all__)


def __getattr__(name):
    return getattr(_simulation, name)


def __dir__():
    return sorted(set(__all__) | set(dir(_simulation)))
