"""The dynamic model layer: acausal components, Lagrange's equations by CasADi
AD, the planetary set, the single spur pair and classic example ODEs, all
delivered as a frozen :class:`System`.  See docs/model.md."""
from casgear.model.components import (Body, Coupling, Ground, Load, Mesh, contact_state, dead_zone,
                                      dead_zone_potential)
from casgear.model.examples import deadzone_oscillator, duffing, lorenz, mathieu, ueda, van_der_pol
from casgear.model.lagrange import Assembly, Equations, derive, null_space
from casgear.model.planetary import (PARAM_BOUNDS, PARAMS, AnalyticTVMS, default_tvms, LinearModel, PlanetaryExcitation, PlanetaryGeometry,
                                     PlanetaryModel, build_planetary, linear_model, planetary_geometry,
                                     planetary_model)
from casgear.model.spur import CosineStiffness, build_spur_pair
from casgear.model.system import Excitation, System, TableExcitation

__all__ = [
    "System", "Excitation", "TableExcitation",
    "Body", "Ground", "Coupling", "Mesh", "Load", "dead_zone", "dead_zone_potential", "contact_state",
    "Assembly", "Equations", "derive", "null_space",
    "PARAMS", "PARAM_BOUNDS", "AnalyticTVMS", "default_tvms", "PlanetaryExcitation", "PlanetaryGeometry", "PlanetaryModel", "LinearModel",
    "planetary_geometry", "planetary_model", "build_planetary", "linear_model",
    "CosineStiffness", "build_spur_pair",
    "duffing", "ueda", "mathieu", "lorenz", "deadzone_oscillator", "van_der_pol",
]
