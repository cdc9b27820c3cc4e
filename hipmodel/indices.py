"""Clinical reading of a hip: centre-edge angle, stress gradient and peak stress.

Every criterion is reported with the threshold it used (hip-models.md §5), so a reader
can see why a hip was called dysplastic or at risk.

References
----------
.. [1] Mavčič B, Pompe B, Antolič V, Daniel M, Iglič A, Kralj-Iglič V (2002).
   Mathematical estimation of stress distribution in normal and dysplastic human hips.
   J Orthop Res 20:1025-1030. doi:10.1016/S0736-0266(02)00014-1
.. [2] Pompe B, Daniel M, Sochor M, et al. (2003). Gradient of contact stress in normal
   and dysplastic human hips. Med Eng Phys 25:379-385.
.. [3] Wiberg G (1939). Studies on dysplastic acetabula and congenital subluxation of
   the hip joint. Acta Chir Scand 83 (Suppl 58).
"""

from __future__ import annotations

from dataclasses import dataclass, field

__all__ = [
    "Criterion",
    "Classification",
    "classify",
    "CE_DYSPLASTIC_DEG",
    "CE_BORDERLINE_DEG",
    "CARTILAGE_DAMAGE_THRESHOLD_PA",
    "GRAVITY",
    "POPULATION_MEANS",
]

#: Centre-edge angle below which a hip is dysplastic [deg] (Wiberg 1939).
CE_DYSPLASTIC_DEG = 20.0
#: Upper end of the borderline band [deg].
CE_BORDERLINE_DEG = 25.0
#: Long-term damage threshold of articular cartilage [Pa] (§5).
CARTILAGE_DAMAGE_THRESHOLD_PA = 2.0e6
#: Standard gravity used to turn body mass into body weight [m/s²]
#: (2 MPa = 2912.5 m⁻² at 70 kg, §5).
GRAVITY = 9.81
#: Population means of Mavčič et al. 2002 (146 normal / 56 dysplastic hips):
#: p_max/W_B [m⁻²], G_p/W_B [m⁻³], ϑ_F [deg].
POPULATION_MEANS = {
    "normal": {"pmax_bw": 2691.6, "gradient_index_bw": -0.445e5, "functional_angle_deg": 117.0},
    "dysplastic": {
        "pmax_bw": 5274.1,
        "gradient_index_bw": 1.481e5,
        "functional_angle_deg": 66.8,
    },
}


@dataclass(frozen=True)
class Criterion:
    """One criterion of the reading.

    Attributes
    ----------
    name : str
        ``"centre_edge_angle"``, ``"stress_gradient"`` or ``"peak_stress"``.
    value : float
        The hip's value [unit].
    unit : str
        Unit of ``value`` and ``threshold``.
    category : str
        ``"normal"``, ``"borderline"``, ``"dysplastic"`` or ``"at_risk"``.
    rule : str
        The threshold rule in words.
    """

    name: str
    value: float
    unit: str
    category: str
    rule: str


@dataclass(frozen=True)
class Classification:
    """Clinical reading.

    Attributes
    ----------
    overall : str
        ``"at_risk"`` if the peak stress exceeds the damage threshold, else
        ``"dysplastic"`` if ϑCE or G_p say so, else ``"borderline"`` if ϑCE lies in the
        borderline band, else ``"normal"``.
    criteria : list of Criterion
        Each criterion with its value and threshold.
    """

    overall: str
    criteria: list[Criterion] = field(default_factory=list)


def classify(
    theta_ce_deg: float,
    gradient_index_bw: float,
    p_max_pa: float | None = None,
) -> Classification:
    """Clinical reading from ϑCE, the stress-gradient index and (if known) the peak.

    Parameters
    ----------
    theta_ce_deg : float
        Centre-edge angle [deg].
    gradient_index_bw : float
        Stress gradient index G_p/W_B [m⁻³].
    p_max_pa : float, optional
        Peak contact stress [Pa]; needs the body weight.

    Returns
    -------
    Classification

    Examples
    --------
    >>> classify(32.0, -4.2e4, 2.2e6).overall
    'at_risk'
    >>> classify(18.0, 1.0e5).overall
    'dysplastic'
    """
    crit: list[Criterion] = []
    if theta_ce_deg < CE_DYSPLASTIC_DEG:
        ce_cat = "dysplastic"
    elif theta_ce_deg < CE_BORDERLINE_DEG:
        ce_cat = "borderline"
    else:
        ce_cat = "normal"
    crit.append(
        Criterion(
            "centre_edge_angle",
            theta_ce_deg,
            "deg",
            ce_cat,
            f"ϑCE < {CE_DYSPLASTIC_DEG:g}° dysplastic, {CE_DYSPLASTIC_DEG:g}–"
            f"{CE_BORDERLINE_DEG:g}° borderline, ≥ {CE_BORDERLINE_DEG:g}° normal",
        )
    )
    gp_cat = "dysplastic" if gradient_index_bw > 0 else "normal"
    crit.append(
        Criterion(
            "stress_gradient",
            gradient_index_bw,
            "m^-3",
            gp_cat,
            "G_p/W_B > 0 (stress pole outside the weight-bearing area) dysplastic, < 0 normal",
        )
    )
    at_risk = False
    if p_max_pa is not None:
        at_risk = p_max_pa > CARTILAGE_DAMAGE_THRESHOLD_PA
        crit.append(
            Criterion(
                "peak_stress",
                p_max_pa / 1e6,
                "MPa",
                "at_risk" if at_risk else "normal",
                f"p_max > {CARTILAGE_DAMAGE_THRESHOLD_PA / 1e6:g} MPa (long-term cartilage "
                "damage threshold) at risk",
            )
        )
    if at_risk:
        overall = "at_risk"
    elif "dysplastic" in (ce_cat, gp_cat):
        overall = "dysplastic"
    elif ce_cat == "borderline":
        overall = "borderline"
    else:
        overall = "normal"
    return Classification(overall, crit)
