"""The reading and the headline values of a stored analysis, the same on every page,
list, report, file and API response.

With a necrosis the patient's state is the necrotic head: its values come first and are
labelled, the intact ones beside them. Records stored before the reading covered every
criterion (model versions before 1.1) get their reading re-derived here from their stored
numbers with today's rules, and say so; their numbers are never changed.
"""

from __future__ import annotations

from typing import Any

from app.services.compute import classification_dict
from hipmodel.indices import RULES, Classification, Criterion, read_hip

__all__ = ["current_results", "summary", "intact_message"]

_HEADLINE = ("pole_theta_deg", "pmax_bw", "pmax_mpa", "gradient_index_bw",
             "gradient_index_mpa_per_m", "functional_angle_deg")


def current_results(inputs: dict[str, Any], results: dict[str, Any]) -> dict[str, Any]:
    """``results`` with a reading of today's form (``basis``, all three criteria).

    A result stored before that form gets its reading re-derived from its own stored
    values (ϑCE, G_p/W_B, p_max/W_B, body weight, necrotic stress) and carries
    ``classification.rederived`` naming the version it was stored with.
    """
    c = results.get("classification") or {}
    if "basis" in c:
        return results if "headline" in c else _graded(results)
    s = results["stress"]
    nec = results.get("necrosis_stress")
    nec_values = None
    if nec is not None:
        ok = bool(nec.get("valid"))
        nec_values = (nec.get("gradient_index_bw") if ok else None,
                      nec.get("pmax_bw") if ok else None, nec.get("message"))
    reading, intact = read_hip(float(inputs["ce_deg"]), s["gradient_index_bw"], s["pmax_bw"],
                               results.get("body_weight_n"), necrosis=nec_values)
    out = dict(results)
    out["classification"] = classification_dict(reading)
    out["classification"]["rederived"] = (
        f"stored with {results.get('model_version', 'an earlier version')}; reading "
        "re-derived from the stored values with the current criteria")
    out["classification_intact"] = None if intact is None else classification_dict(intact)
    return out


def _classification(c: dict[str, Any]) -> Classification:
    """A stored reading block back as the model's object (its criteria as stored)."""
    crits = []
    for k in c["criteria"]:
        rule = RULES["peak_stress_normalised" if k["name"] == "peak_stress"
                     and k.get("basis") == "normalised" else k["name"]]
        crits.append(Criterion(k["name"], k["value"], k["unit"], k["category"], k["rule"],
                               float(k.get("threshold", rule.threshold)),
                               k.get("explanation") or "", k.get("basis"), k.get("reason"),
                               rule.normal_range, rule.symbol))
    return Classification(c["overall"], crits, c.get("basis", "intact"),
                          c.get("evaluated_overall", c["overall"]))


def _graded(results: dict[str, Any]) -> dict[str, Any]:
    """A result stored before the graded reading (flags, headline, each value against
    its threshold, the normal ranges) with them added from its own stored reading; its
    categories and numbers are unchanged."""
    out = dict(results)
    for key in ("classification", "classification_intact"):
        c = results.get(key)
        if c:
            graded = classification_dict(_classification(c))
            out[key] = {**c, "flags": graded["flags"], "headline": graded["headline"],
                        "criteria": [{**old, **{f: new[f] for f in
                                                ("flags", "ratio", "against",
                                                 "normal_range")}}
                                     for old, new in zip(c["criteria"], graded["criteria"],
                                                         strict=True)]}
    return out


def summary(results: dict[str, Any]) -> dict[str, Any]:
    """Headline of a (current) result: the patient's state and, with a necrosis, the
    intact head beside it.

    Returns
    -------
    dict
        ``basis`` (``"intact"`` or ``"necrosis"``), ``reading``, ``headline`` (the
        graded reading in words), ``flags``, ``complete``, ``R_bw``, ``theta_R_deg``,
        ``stress_message`` (why the intact head has no stress, else None) and the stress
        values of the patient's state (None when the
        necrotic head could not be evaluated); with a necrosis also ``intact`` (the same
        stress values and the reading of the intact head).
    """
    c = results["classification"]
    f = results["force"]
    out: dict[str, Any] = {"basis": c["basis"], "reading": c["overall"],
                           "headline": c.get("headline", c["overall"].replace("_", " ")),
                           "flags": c.get("flags", []),
                           "complete": c["complete"], "R_bw": f["R_bw"],
                           "theta_R_deg": f["theta_R_deg"],
                           "stress_message": intact_message(results)}
    intact = results["stress"]
    if c["basis"] == "necrosis":
        nec = results.get("necrosis_stress") or {}
        ok = bool(nec.get("valid"))
        out.update({k: nec.get(k) if ok else None for k in _HEADLINE})
        out["intact"] = {k: intact.get(k) for k in _HEADLINE}
        ci = results.get("classification_intact") or {}
        out["intact"]["reading"] = ci.get("overall")
    else:
        out.update({k: intact.get(k) for k in _HEADLINE})
    return out


def intact_message(results: dict[str, Any]) -> str | None:
    """Why the contact-stress model gives no number for the (intact) hip, in plain
    words; None when it does."""
    s = results.get("stress") or {}
    return None if s.get("valid", True) else str(s.get("message") or s.get("reason"))
