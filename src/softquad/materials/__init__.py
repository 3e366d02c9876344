"""Constitutive laws as pure vectorised functions of the deformation gradient ``F``.

Every law is a frozen dataclass ``Law(mu, lam)`` (Lamé-like constants in Pa, validated with
:class:`softquad.errors.MaterialError`) with ``Law.from_youngs(E, nu)`` and the methods

* ``energy_density(F) -> (q,)``          [J/m^3]
* ``pk1(F) -> (q, 3, 3)``                first Piola-Kirchhoff stress ``dpsi/dF`` [Pa]
* ``tangent(F, project=False) -> (q, 9, 9)``  ``dvec(P)/dvec(F)``, row-major vec
  (``3*i + j <-> F[i, j]``); ``project=True`` clamps negative eigenvalues of the analytic
  eigensystem to 0 (PSD projection).

``F`` has shape ``(q, 3, 3)``.
"""

from .base import (
    IsotropicMaterial,
    cofactor,
    cofactor_hessian,
    det3,
    eigen_to_tangent,
    isotropic_eigensystem,
    lame_from_youngs,
    linear_elasticity_tensor,
    rotation_variant_svd,
    signed_singular_values,
    youngs_from_lame,
)
from .corotational import Corotational
from .linear import LinearElastic
from .neo_hookean import NeoHookean
from .stable_neo_hookean import StableNeoHookean

#: Registry: name used in scene files -> law class.
MATERIAL_LAWS: dict[str, type[IsotropicMaterial]] = {
    "stable_neo_hookean": StableNeoHookean,
    "neo_hookean": NeoHookean,
    "corotational": Corotational,
    "linear": LinearElastic,
}

__all__ = [
    "MATERIAL_LAWS",
    "Corotational",
    "IsotropicMaterial",
    "LinearElastic",
    "NeoHookean",
    "StableNeoHookean",
    "cofactor",
    "cofactor_hessian",
    "det3",
    "eigen_to_tangent",
    "isotropic_eigensystem",
    "lame_from_youngs",
    "linear_elasticity_tensor",
    "rotation_variant_svd",
    "signed_singular_values",
    "youngs_from_lame",
]
