"""Clinical reading of a hip: centre-edge angle, stress gradient and peak stress.

Every reading holds all three criteria of docs/models.md §5, each with the threshold it
applied, the reason for that threshold and its source, so a reader can see why a hip was
called dysplastic or at risk. A criterion that cannot be evaluated (a necrotic head
outside the necrosis model's validity) is listed as ``not_evaluated`` with the reason,
and the overall reading is then ``incomplete``: nothing is dropped silently.

References
----------
.. [1] Mavčič B, Pompe B, Antolič V, Daniel M, Iglič A, Kralj-Iglič V (2002).
   Mathematical estimation of stress distribution in normal and dysplastic human hips.
   J Orthop Res 20:1025-1030. doi:10.1016/S0736-0266(02)00014-1
.. [2] Pompe B, Daniel M, Sochor M, et al. (2003). Gradient of contact stress in normal
   and dysplastic human hips. Med Eng Phys 25:379-385.
.. [3] Wiberg G (1939). Studies on dysplastic acetabula and congenital subluxation of
   the hip joint. Acta Chir Scand 83 (Suppl 58).
.. [4] Daniel M (2004). Mathematical simulation of the hip joint loading. Dissertation,
   CTU Prague, §5.3.2 (clinical study, normalised peak-stress threshold).
"""

from __future__ import annotations

from dataclasses import dataclass, field

__all__ = [
    "Criterion",
    "Classification",
    "classify",
    "read_hip",
    "CE_DYSPLASTIC_DEG",
    "CE_BORDERLINE_DEG",
    "CARTILAGE_DAMAGE_THRESHOLD_PA",
    "PEAK_STRESS_THRESHOLD_BW",
    "GRAVITY",
    "POPULATION_MEANS",
    "CRITERIA",
    "DISCLAIMER",
    "Rule",
    "RULES",
]

#: Centre-edge angle below which a hip is dysplastic [deg] (Wiberg 1939; Daniel 2004).
CE_DYSPLASTIC_DEG = 20.0
#: Upper end of the borderline band [deg] (a common clinical convention after Wiberg).
CE_BORDERLINE_DEG = 25.0
#: Long-term damage threshold of articular cartilage [Pa] (§5).
CARTILAGE_DAMAGE_THRESHOLD_PA = 2.0e6
#: The same threshold normalised to body weight, p_max/W_B [m⁻²], as the dissertation's
#: clinical study applied it (Daniel 2004 §5.3.2): 2 MPa for a body mass of 70 kg.
PEAK_STRESS_THRESHOLD_BW = 2912.5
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
#: The criteria of every reading, in this order.
CRITERIA = ("centre_edge_angle", "stress_gradient", "peak_stress")
#: What the reading is, said wherever it is shown.
DISCLAIMER = (
    "This reading is a biomechanical estimate from a model of the hip in one-legged "
    "stance on an AP radiograph; it supports, and does not replace, clinical judgement."
)

_SEVERITY = {"normal": 0, "borderline": 1, "dysplastic": 2, "at_risk": 3}


@dataclass(frozen=True)
class Rule:
    """Threshold and normal range of one criterion: the one source of these numbers for
    the reading, its explanations, the pages, the reports and /help.

    Attributes
    ----------
    name : str
        Criterion name (:data:`CRITERIA`); the peak stress has two forms,
        ``"peak_stress"`` (with a body mass, MPa) and ``"peak_stress_normalised"``.
    symbol : str
        Symbol of the value, as the pages write it (``"ϑCE"``, ``"G_p/W_B"``, ``"p_max"``).
    unit : str
        Unit of the threshold and the normal range (as in :class:`Criterion`).
    threshold : float
        The value at which the criterion flags [unit].
    flags_below : bool
        True if the criterion flags below the threshold (ϑCE), False above it.
    flag : str
        Category when the criterion flags (``"dysplastic"`` or ``"at_risk"``).
    normal_low, normal_high : float or None
        Normal range, inclusive [unit]; None where open.
    """

    name: str
    symbol: str
    unit: str
    threshold: float
    flags_below: bool
    flag: str
    normal_low: float | None
    normal_high: float | None

    @property
    def bound(self) -> str:
        """The normal range without the symbol, e.g. ``"≥ 25°"`` or ``"≤ 2 MPa"``."""
        unit = {"deg": "°", "MPa": " MPa", "m^-2": " m⁻²", "m^-3": " m⁻³"}[self.unit]
        if self.normal_low is not None:
            return f"≥ {self.normal_low:g}{unit}"
        return f"≤ {self.normal_high:g}{unit if self.normal_high else ''}"

    @property
    def normal_range(self) -> str:
        """The normal range in words, e.g. ``"ϑCE ≥ 25°"`` or ``"p_max ≤ 2 MPa"``."""
        return f"{self.symbol} {self.bound}"


#: The criteria's thresholds and normal ranges (the peak stress in both forms).
RULES: dict[str, Rule] = {r.name: r for r in (
    Rule("centre_edge_angle", "ϑCE", "deg", CE_DYSPLASTIC_DEG, True, "dysplastic",
         CE_BORDERLINE_DEG, None),
    Rule("stress_gradient", "G_p/W_B", "m^-3", 0.0, False, "dysplastic", None, 0.0),
    Rule("peak_stress", "p_max", "MPa", CARTILAGE_DAMAGE_THRESHOLD_PA / 1e6, False,
         "at_risk", None, CARTILAGE_DAMAGE_THRESHOLD_PA / 1e6),
    Rule("peak_stress_normalised", "p_max/W_B", "m^-2", PEAK_STRESS_THRESHOLD_BW, False,
         "at_risk", None, PEAK_STRESS_THRESHOLD_BW),
)}


@dataclass(frozen=True)
class Criterion:
    """One criterion of the reading.

    Attributes
    ----------
    name : str
        ``"centre_edge_angle"``, ``"stress_gradient"`` or ``"peak_stress"``.
    value : float or None
        The hip's value [unit]; None when not evaluated.
    unit : str
        Unit of ``value`` and ``threshold``: ``"deg"``, ``"m^-3"``, ``"MPa"`` or
        ``"m^-2"``.
    category : str
        ``"normal"``, ``"borderline"``, ``"dysplastic"``, ``"at_risk"`` or
        ``"not_evaluated"``.
    rule : str
        The threshold rule in words.
    threshold : float
        The threshold applied [unit].
    explanation : str
        One sentence: what the criterion measures, its threshold and the source.
    basis : str or None
        For the peak stress: ``"absolute"`` (2 MPa with the patient's body weight) or
        ``"normalised"`` (p_max/W_B against 2912.5 m⁻², no body mass given).
    reason : str or None
        Why the criterion was not evaluated, in plain words.
    normal_range : str
        The normal range in words (:attr:`Rule.normal_range`).
    symbol : str
        Symbol of the value (:attr:`Rule.symbol`).
    """

    name: str
    value: float | None
    unit: str
    category: str
    rule: str
    threshold: float
    explanation: str
    basis: str | None = None
    reason: str | None = None
    normal_range: str = ""
    symbol: str = ""

    @property
    def evaluated(self) -> bool:
        """Whether the criterion has a value and a category."""
        return self.category != "not_evaluated"

    @property
    def flags(self) -> bool:
        """Whether the criterion was evaluated and reads other than normal."""
        return self.evaluated and self.category != "normal"

    @property
    def ratio(self) -> float | None:
        """The peak stress as a multiple of its threshold [1] (None for the other
        criteria, whose thresholds are an angle and a sign, and when not evaluated)."""
        if self.name != "peak_stress" or self.value is None or not self.threshold:
            return None
        return self.value / self.threshold

    @property
    def margin(self) -> float | None:
        """Value minus threshold [unit] (None when not evaluated)."""
        return None if self.value is None else self.value - self.threshold


@dataclass(frozen=True)
class Classification:
    """Clinical reading.

    Attributes
    ----------
    overall : str
        ``"at_risk"`` if the peak stress exceeds the damage threshold, else
        ``"dysplastic"`` if ϑCE or G_p say so, else ``"borderline"`` if ϑCE lies in the
        borderline band, else ``"normal"``; ``"incomplete"`` when a criterion could not
        be evaluated.
    criteria : list of Criterion
        The three criteria of :data:`CRITERIA`, each with its value and threshold.
    basis : str
        ``"intact"`` or ``"necrosis"``: which stress state of the head was read.
    evaluated_overall : str
        The overall category from the criteria that were evaluated (equal to
        ``overall`` when the reading is complete).
    """

    overall: str
    criteria: list[Criterion] = field(default_factory=list)
    basis: str = "intact"
    evaluated_overall: str = "normal"

    @property
    def complete(self) -> bool:
        """Whether every criterion was evaluated."""
        return all(c.evaluated for c in self.criteria)

    @property
    def flags(self) -> list[str]:
        """Every category an evaluated criterion flags, the most severe first, each once
        (``["at_risk", "dysplastic"]``; empty when all evaluated criteria are normal)."""
        found = {c.category for c in self.criteria if c.flags}
        return sorted(found, key=_SEVERITY.__getitem__, reverse=True)

    @property
    def headline(self) -> str:
        """The graded reading in words: every flag, and what could not be evaluated,
        e.g. ``"at risk · dysplastic"`` or ``"dysplastic — peak stress and stress
        gradient not evaluable"``."""
        text = " · ".join(f.replace("_", " ") for f in self.flags) or "normal"
        missing = [_NAMES[c.name] for c in sorted(self.criteria, key=lambda c: _ORDER[c.name])
                   if not c.evaluated]
        if missing:
            text += " — " + " and ".join(missing) + " not evaluable"
        return text


_NAMES = {"centre_edge_angle": "centre-edge angle", "stress_gradient": "stress gradient",
          "peak_stress": "peak stress"}
# What a reader misses most comes first in "… not evaluable".
_ORDER = {"peak_stress": 0, "stress_gradient": 1, "centre_edge_angle": 2}


def _ce(theta_ce_deg: float) -> Criterion:
    rule = RULES["centre_edge_angle"]
    if theta_ce_deg < CE_DYSPLASTIC_DEG:
        cat = "dysplastic"
    elif theta_ce_deg < CE_BORDERLINE_DEG:
        cat = "borderline"
    else:
        cat = "normal"
    return Criterion(
        "centre_edge_angle", theta_ce_deg, "deg", cat,
        f"ϑCE < {CE_DYSPLASTIC_DEG:g}° dysplastic, {CE_DYSPLASTIC_DEG:g}–"
        f"{CE_BORDERLINE_DEG:g}° borderline, ≥ {CE_BORDERLINE_DEG:g}° normal",
        rule.threshold,
        "Wiberg's centre-edge angle measures how far the acetabular roof covers the femoral "
        f"head laterally: below {CE_DYSPLASTIC_DEG:g}° the hip is dysplastic (Wiberg 1939, "
        f"the split used by Daniel 2004); {CE_DYSPLASTIC_DEG:g}–{CE_BORDERLINE_DEG:g}° is "
        "borderline by the common clinical convention after Wiberg.",
        normal_range=rule.normal_range, symbol=rule.symbol,
    )


def _e5(value: float) -> str:
    """``-44500.0`` → ``−0.445 ×10⁵``, the way the papers print gradient indices."""
    return f"{value / 1e5:+.3f} ×10⁵".replace("-", "−")


_GP_RULE = "G_p/W_B > 0 (stress pole outside the weight-bearing area) dysplastic, ≤ 0 normal"
_GP_TEXT = (
    "The stress-gradient index is the slope of the contact stress at the lateral "
    "acetabular rim; a positive value means the stress pole lies outside the "
    "weight-bearing area and stress rises towards the rim, as in dysplastic hips "
    "(Pompe et al. 2003; population means "
    f"{_e5(POPULATION_MEANS['normal']['gradient_index_bw'])} m⁻³ normal, "
    f"{_e5(POPULATION_MEANS['dysplastic']['gradient_index_bw'])} m⁻³ dysplastic, "
    "Mavčič et al. 2002)."
)


def _gp(gradient_index_bw: float | None, reason: str | None) -> Criterion:
    rule = RULES["stress_gradient"]
    if gradient_index_bw is None:
        return Criterion("stress_gradient", None, "m^-3", "not_evaluated", _GP_RULE,
                         rule.threshold, _GP_TEXT, reason=reason,
                         normal_range=rule.normal_range, symbol=rule.symbol)
    cat = rule.flag if gradient_index_bw > rule.threshold else "normal"
    return Criterion("stress_gradient", gradient_index_bw, "m^-3", cat, _GP_RULE,
                     rule.threshold, _GP_TEXT, normal_range=rule.normal_range,
                     symbol=rule.symbol)


def _peak(pmax_bw: float | None, body_weight_n: float | None,
          reason: str | None) -> Criterion:
    absolute = RULES["peak_stress"]
    if body_weight_n is not None:
        mass = body_weight_n / GRAVITY
        rule = absolute
        words = (f"p_max > {rule.threshold:g} MPa at risk (long-term cartilage damage "
                 "threshold)")
        text = (
            f"Peak contact stress above about {rule.threshold:g} MPa is associated with "
            "long-term damage of the articular cartilage (Mavčič et al. 2002; Daniel 2004 "
            f"§5.3.2); applied to the patient's own body weight ({mass:.0f} kg)."
        )
        value = None if pmax_bw is None else pmax_bw * body_weight_n / 1e6
        basis = "absolute"
    else:
        rule = RULES["peak_stress_normalised"]
        words = (f"p_max/W_B > {rule.threshold:g} m^-2 at risk ({absolute.threshold:g} MPa "
                 "for 70 kg; no body mass given)")
        text = (
            f"Peak contact stress above about {absolute.threshold:g} MPa is associated "
            "with long-term damage of the articular cartilage; no body mass was given, so "
            "the normalised threshold of the dissertation's clinical study is applied, "
            f"p_max/W_B > {rule.threshold:g} m⁻², which is {absolute.threshold:g} MPa for "
            "a body mass of 70 kg (Daniel 2004 §5.3.2)."
        )
        value, basis = pmax_bw, "normalised"
    if value is None:
        return Criterion("peak_stress", None, rule.unit, "not_evaluated", words,
                         rule.threshold, text, basis, reason, rule.normal_range,
                         rule.symbol)
    cat = rule.flag if value > rule.threshold else "normal"
    return Criterion("peak_stress", value, rule.unit, cat, words, rule.threshold, text,
                     basis, normal_range=rule.normal_range, symbol=rule.symbol)


def classify(
    theta_ce_deg: float,
    gradient_index_bw: float | None,
    pmax_bw: float | None,
    body_weight_n: float | None = None,
    *,
    basis: str = "intact",
    reason: str | None = None,
) -> Classification:
    """Clinical reading from ϑCE, the stress-gradient index and the peak stress (§5).

    Parameters
    ----------
    theta_ce_deg : float
        Centre-edge angle [deg].
    gradient_index_bw : float or None
        Stress gradient index G_p/W_B [m⁻³]; None when the stress state could not be
        evaluated.
    pmax_bw : float or None
        Peak contact stress p_max/W_B [m⁻²]; None when not evaluated.
    body_weight_n : float, optional
        Body weight W_B [N]. With it the peak is compared in MPa with 2 MPa; without it
        p_max/W_B is compared with 2912.5 m⁻² (Daniel 2004 §5.3.2).
    basis : {"intact", "necrosis"}
        Which stress state of the head the values describe.
    reason : str, optional
        Why the stress criteria were not evaluated (when their values are None).

    Returns
    -------
    Classification

    Examples
    --------
    Hip A of Daniel 2004, Tab. 5.5, with and without its body mass:

    >>> classify(32.0, -4.2e4, 3581.7, 70 * GRAVITY).overall
    'at_risk'
    >>> classify(32.0, -4.2e4, 3581.7).overall
    'at_risk'
    >>> classify(18.0, 1.0e5, 2500.0).overall
    'dysplastic'
    >>> classify(18.0, None, None, reason="cap beyond the rim").overall
    'incomplete'
    """
    crit = [_ce(theta_ce_deg), _gp(gradient_index_bw, reason),
            _peak(pmax_bw, body_weight_n, reason)]
    cats = [c.category for c in crit if c.evaluated]
    # at risk > dysplastic > borderline > normal; a borderline stress cannot occur.
    found = max(cats, key=_SEVERITY.__getitem__)
    complete = len(cats) == len(crit)
    return Classification(found if complete else "incomplete", crit, basis, found)


def read_hip(
    theta_ce_deg: float,
    gradient_index_bw: float | None,
    pmax_bw: float | None,
    body_weight_n: float | None = None,
    *,
    necrosis: tuple[float | None, float | None, str | None] | None = None,
    reason: str | None = None,
) -> tuple[Classification, Classification | None]:
    """The reading of a hip as it is, and of its intact head when it has a necrosis.

    Parameters
    ----------
    theta_ce_deg, gradient_index_bw, pmax_bw, body_weight_n
        As for :func:`classify`, of the intact head (the stress values None when the
        contact-stress model cannot describe the hip).
    necrosis : tuple, optional
        ``(G_p/W_B [m⁻³], p_max/W_B [m⁻²], message)`` of the necrotic head; the two
        values are None, and ``message`` says why, when the necrosis lies outside its
        model's validity.
    reason : str, optional
        Why the intact head's stress criteria were not evaluated, in plain words.

    Returns
    -------
    reading : Classification
        Of the necrotic head (``basis == "necrosis"``, incomplete when it could not be
        evaluated) when a necrosis is given, else of the intact head (§5: the reading
        describes the hip as it is).
    intact : Classification or None
        Of the intact head when a necrosis is given, else None.
    """
    intact = classify(theta_ce_deg, gradient_index_bw, pmax_bw, body_weight_n,
                      reason=reason)
    if necrosis is None:
        return intact, None
    gp, pmax, message = necrosis
    reason = None if gp is not None and pmax is not None else (
        f"the necrotic head could not be evaluated: {message}")
    necrotic = classify(theta_ce_deg, gp, pmax, body_weight_n, basis="necrosis",
                        reason=reason)
    return necrotic, intact
