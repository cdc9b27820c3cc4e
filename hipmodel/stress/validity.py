"""Validity of the contact-stress model and the reasons it refuses a hip.

The force must point into the acetabular hemisphere and the weight-bearing area must not
be smaller than :data:`MIN_FUNCTIONAL_ANGLE_DEG`; a refused hip carries the reason
:data:`OUTSIDE` or :data:`TOO_SMALL` and, when strict, raises
:class:`~hipmodel.validation.ModelDomainError` with the explanation.
"""

from __future__ import annotations

import numpy as np

from hipmodel.validation import ModelDomainError

__all__ = ["MIN_FUNCTIONAL_ANGLE", "MIN_FUNCTIONAL_ANGLE_DEG"]

#: Smallest functional angle ϑ_F of the weight-bearing area (area / 2r²) for which the
#: cosine model gives a result [deg]. Below it the loaded band, r ϑ_F wide (4.4 mm at
#: r = 25 mm), is no wider than the cartilage layers are thick, which the model treats as
#: thin; the predicted peak there exceeds 20 MPa at 70 kg, ten times the damage threshold.
#: Dysplastic hips average ϑ_F = 66.8°, normal ones 117.0° (Mavčič et al. 2002, spec §5).
#: Reached at ϑCE + ϑR ≈ 3.34° in the frontal plane.
MIN_FUNCTIONAL_ANGLE_DEG = 10.0
#: :data:`MIN_FUNCTIONAL_ANGLE_DEG` in radians.
MIN_FUNCTIONAL_ANGLE = float(np.radians(MIN_FUNCTIONAL_ANGLE_DEG))


OUTSIDE = "force_outside_acetabulum"
TOO_SMALL = "weight_bearing_area_too_small"


def _validity(R, eps, functional_angle, limit=MIN_FUNCTIONAL_ANGLE):
    """Validity of the contact-stress model and the reason where it fails.

    The force must point into the hemisphere (R > 0, ε = π/2 − ϑ_Ra > 0) and the
    weight-bearing area must not be smaller than ϑ_F = ``limit`` [rad].
    """
    into = (R > 0) & (eps > 0)
    valid = into & (functional_angle >= limit)
    reason = np.where(valid, "", np.where(into, TOO_SMALL, OUTSIDE))
    return valid, reason


def _deg(angle: float) -> str:
    """An angle [rad] in degrees for a message: two decimals, or two digits if tiny."""
    d = float(np.degrees(angle))
    return f"{d:.2f}" if abs(d) >= 0.01 else f"{d:.2g}"


def plain_reason(reason: str, eps: float, functional_angle: float, frontal: bool,
                 limit: float = MIN_FUNCTIONAL_ANGLE) -> str:
    """Why the stress model gives no number for a hip, in plain words for the reading
    (ε and ϑ_F in rad; ``frontal``: ε is ϑCE + ϑR)."""
    if reason == OUTSIDE:
        sum_ = (f" (ϑCE + ϑR = {_deg(eps).replace('-', '−')}°, not above 0°)" if frontal
                else "")
        return ("the contact-stress model cannot describe this hip: the hip joint force "
                f"points at or beyond the lateral rim of the acetabulum{sum_}, so no "
                "weight-bearing area is left to carry it; no peak stress or stress "
                "gradient is computed")
    sum_ = f", ϑCE + ϑR = {_deg(eps)}°" if frontal else ""
    return ("the contact-stress model cannot describe this hip: its weight-bearing area "
            f"is too small (functional angle ϑ_F = {_deg(functional_angle)}°, the model "
            f"needs at least {np.degrees(limit):g}°{sum_}); no peak stress or stress "
            "gradient is computed")


def _domain_error(reason: str, eps: float, functional_angle: float, frontal: bool,
                  where: str, limit: float) -> ModelDomainError:
    """The explanation of one refused hip (ε and ϑ_F in rad)."""
    plain = plain_reason(reason, eps, functional_angle, frontal, limit)
    if reason == OUTSIDE:
        return ModelDomainError(
            OUTSIDE,
            "outside the contact-stress model's validity: the resultant force points at "
            "or beyond the acetabular rim, so the hemisphere cannot carry it "
            f"(ϑCE + ϑR ≤ 0°){where}", plain,
        )
    sum_ = f", ϑCE + ϑR = {_deg(eps)}°" if frontal else ""
    return ModelDomainError(
        TOO_SMALL,
        "outside the contact-stress model's validity: the weight-bearing area is too "
        f"small for the model (functional angle ϑ_F = {_deg(functional_angle)}°, "
        f"below the limit of {np.degrees(limit):g}°; the resultant force points "
        f"only {_deg(eps)}° inside the acetabular rim{sum_}){where}. The cosine "
        "model treats the cartilage as a thin layer, which a band this narrow is not; "
        "dysplastic hips average ϑ_F = 66.8° (Mavčič et al. 2002)", plain,
    )


def _raise_first(valid, reason, eps, functional_angle, frontal, limit):
    """Raise the explanation of the first hip that is not valid, if any; ``frontal``
    (per hip or for all) says whether ε is ϑCE + ϑR."""
    bad = np.flatnonzero(~np.ravel(valid))
    if bad.size == 0:
        return
    i = int(bad[0])
    where = f" for hip {i}" if np.size(valid) > 1 else ""
    in_plane = bool(np.ravel(np.broadcast_to(frontal, np.shape(valid)))[i])
    raise _domain_error(str(np.ravel(reason)[i]), float(np.ravel(eps)[i]),
                        float(np.ravel(functional_angle)[i]), in_plane, where, limit)

