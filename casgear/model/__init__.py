"""The dynamic model layer: acausal components, Lagrange's equations by CasADi
AD, the planetary set, the single spur pair and classic example ODEs, all
delivered as a frozen :class:`System`.  See docs/model.md."""
from casgear import _lazy_attributes

# name -> module: imported on first use (PEP 562), so importing the package is cheap
__getattr__, __dir__ = _lazy_attributes(__name__, {
    "Body": "casgear.model.components",
    "Coupling": "casgear.model.components",
    "Ground": "casgear.model.components",
    "Load": "casgear.model.components",
    "Mesh": "casgear.model.components",
    "contact_state": "casgear.model.components",
    "dead_zone": "casgear.model.components",
    "dead_zone_potential": "casgear.model.components",
    "deadzone_oscillator": "casgear.model.examples",
    "duffing": "casgear.model.examples",
    "lorenz": "casgear.model.examples",
    "mathieu": "casgear.model.examples",
    "ueda": "casgear.model.examples",
    "van_der_pol": "casgear.model.examples",
    "Assembly": "casgear.model.lagrange",
    "Equations": "casgear.model.lagrange",
    "derive": "casgear.model.lagrange",
    "null_space": "casgear.model.lagrange",
    "PARAM_BOUNDS": "casgear.model.planetary",
    "PARAMS": "casgear.model.planetary",
    "AnalyticTVMS": "casgear.model.planetary",
    "default_tvms": "casgear.model.planetary",
    "LinearModel": "casgear.model.planetary",
    "PlanetaryExcitation": "casgear.model.planetary",
    "PlanetaryGeometry": "casgear.model.planetary",
    "PlanetaryModel": "casgear.model.planetary",
    "build_planetary": "casgear.model.planetary",
    "linear_model": "casgear.model.planetary",
    "planetary_geometry": "casgear.model.planetary",
    "planetary_model": "casgear.model.planetary",
    "Speeds": "casgear.model.speeds",
    "omega_for": "casgear.model.speeds",
    "operating_speeds": "casgear.model.speeds",
    "CosineStiffness": "casgear.model.spur",
    "build_spur_pair": "casgear.model.spur",
    "Excitation": "casgear.model.system",
    "System": "casgear.model.system",
    "TableExcitation": "casgear.model.system",
})

__all__ = [
    "System", "Excitation", "TableExcitation",
    "Body", "Ground", "Coupling", "Mesh", "Load", "dead_zone", "dead_zone_potential", "contact_state",
    "Assembly", "Equations", "derive", "null_space",
    "PARAMS", "PARAM_BOUNDS", "AnalyticTVMS", "default_tvms", "PlanetaryExcitation", "PlanetaryGeometry", "PlanetaryModel", "LinearModel",
    "planetary_geometry", "planetary_model", "build_planetary", "linear_model",
    "Speeds", "operating_speeds", "omega_for",
    "CosineStiffness", "build_spur_pair",
    "duffing", "ueda", "mathieu", "lorenz", "deadzone_oscillator", "van_der_pol",
]
