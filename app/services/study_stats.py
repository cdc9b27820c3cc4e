"""Statistics of a batch run, as in the dissertation's clinical study (Daniel 2004 §5.3).

For each way of forming groups — the ``group`` column, and each criterion of the reading
(ϑCE < 20°, the sign of G_p, the peak stress against its threshold) — every group gets
n, mean, SD (n − 1) and median of p_max/W_B, G_p/W_B, ϑ_F and R/W_B; every pair of groups
a two-tailed t-test with pooled variance; and every further numeric column of the file
(a clinical score such as the Harris hip score) a two-sample Kolmogorov–Smirnov test.
Each result is correlated with ϑCE (Pearson and Spearman) and fitted with a curve
(:data:`FIT_MODELS`): p_max/W_B, which rises steeply as the rim uncovers the head, with
an exponential ``y = a·exp(b·ϑCE)`` (straight line through ln y, ``linregress``), the
others with a quadratic polynomial ``y = a0 + a1·ϑCE + a2·ϑCE²`` (least squares). R² is
always ``1 − SS_res/SS_tot`` of y itself.

All tests are those of :mod:`scipy.stats` (``describe``, ``ttest_ind(equal_var=True)``,
``ks_2samp``, ``pearsonr``, ``spearmanr``). Only rows with ``status == "ok"`` and a
value count; with a necrosis the values are those of the necrotic head (the patient's
state), as in the output table.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass
from itertools import combinations
from typing import Any

import numpy as np
from scipy import stats

from app.services.batch import BatchRun, parse_number
from hipmodel.indices import RULES

__all__ = ["QUANTITIES", "MAX_GROUPS", "Grouping", "groupings", "numeric_extra_columns",
           "study_statistics", "study_figures", "fit_curve", "FIT_MODELS", "evaluate_fit"]

#: Results summarised, with their symbol and unit.
QUANTITIES: dict[str, tuple[str, str]] = {
    "pmax_bw": ("p_max/W_B", "m^-2"),
    "gradient_index_bw": ("G_p/W_B", "m^-3"),
    "functional_angle_deg": ("ϑ_F", "deg"),
    "R_bw": ("R/W_B", "1"),
}
#: The curve fitted to each result against ϑCE [deg].
FIT_MODELS: dict[str, dict[str, str]] = {
    "pmax_bw": {"model": "exponential",
                "equation": "y = a·exp(b·ϑCE) (least squares on ln y; ϑCE in deg)"},
    "gradient_index_bw": {"model": "quadratic",
                          "equation": "y = a0 + a1·ϑCE + a2·ϑCE² (least squares; ϑCE in deg)"},
    "functional_angle_deg": {"model": "quadratic",
                             "equation": "y = a0 + a1·ϑCE + a2·ϑCE² (least squares; "
                                         "ϑCE in deg)"},
    "R_bw": {"model": "quadratic",
             "equation": "y = a0 + a1·ϑCE + a2·ϑCE² (least squares; ϑCE in deg)"},
}

# The thresholds of the reading's one registry (hipmodel.indices.RULES).
_CE = f"{RULES['centre_edge_angle'].threshold:g}°"
_GP = f"{RULES['stress_gradient'].threshold:g}"
_RULES = (
    ("centre_edge_angle", f"centre-edge angle (ϑCE < {_CE} dysplastic)",
     {"dysplastic": f"ϑCE < {_CE}", "borderline": f"ϑCE ≥ {_CE}", "normal": f"ϑCE ≥ {_CE}"}),
    ("stress_gradient", f"stress gradient (G_p/W_B > {_GP} dysplastic)",
     {"dysplastic": f"G_p/W_B > {_GP}", "normal": f"G_p/W_B ≤ {_GP}"}),
    ("peak_stress", f"peak stress ({RULES['peak_stress'].threshold:g} MPa with a body mass, "
                    f"else p_max/W_B {RULES['peak_stress_normalised'].threshold:g} m⁻²)",
     {"at_risk": "p_max above threshold", "normal": "p_max at or below threshold"}),
)


#: Most groups of one grouping that get statistics (pairs of groups are tested).
MAX_GROUPS = 24
#: Most carried-through columns that get a histogram (each is a figure on the page).
MAX_EXTRA_FIGURES = 12


@dataclass(frozen=True)
class Grouping:
    """One way of forming groups: a label per output row (None: in no group)."""

    name: str
    title: str
    labels: list[str | None]

    @property
    def groups(self) -> list[str]:
        """Group labels in order of first appearance."""
        return list(dict.fromkeys(x for x in self.labels if x is not None))


def groupings(run: BatchRun) -> list[Grouping]:
    """The ``group`` column (when any good row has one), then each criterion's split."""
    out = []
    if any(r.ok and r.group for r in run.rows):
        out.append(Grouping("group", "group column",
                            [r.group if r.ok else None for r in run.rows]))
    for name, title, names in _RULES:
        out.append(Grouping(name, title, [names.get(r.criteria.get(name, "")) if r.ok
                                          else None for r in run.rows]))
    return out


def numeric_extra_columns(run: BatchRun) -> dict[str, list[float | None]]:
    """Carried-through columns whose every non-blank cell is a number, with their
    values per row (None for a blank cell or a row with an error)."""
    out: dict[str, list[float | None]] = {}
    for j, name in enumerate(run.extra_columns):
        cells = [r.extra[j] for r in run.rows]
        nums = [None if c is None else parse_number(c) for c in cells]
        if any(c is not None and (v is None or not math.isfinite(v))
               for c, v in zip(cells, nums, strict=True)) or all(v is None for v in nums):
            continue
        out[name] = [v if r.ok else None for r, v in zip(run.rows, nums, strict=True)]
    return out


def _f(v: Any) -> float | None:
    v = float(v)
    return v if math.isfinite(v) else None


def _describe(x: np.ndarray) -> dict[str, Any]:
    if x.size == 0:
        return {"n": 0, "mean": None, "sd": None, "median": None}
    d = stats.describe(x)  # variance with n − 1
    return {"n": int(d.nobs), "mean": _f(d.mean),
            "sd": _f(math.sqrt(d.variance)) if x.size > 1 else None,
            "median": _f(np.median(x))}


def _values(run: BatchRun, key: str) -> np.ndarray:
    return np.array([np.nan if not r.ok or r.values.get(key) is None else r.values[key]
                     for r in run.rows], dtype=float)


def evaluate_fit(fit: dict[str, Any], x: Any) -> np.ndarray:
    """The fitted curve at ``x`` [deg] (``fit`` as returned by :func:`fit_curve`)."""
    x = np.asarray(x, dtype=float)
    c = fit["coefficients"]
    if fit["model"] == "exponential":
        return np.asarray(c[0] * np.exp(c[1] * x))
    return np.asarray(np.polynomial.polynomial.polyval(x, c))


def fit_curve(x: np.ndarray, y: np.ndarray, model: str = "quadratic") -> dict[str, Any] | None:
    """Fit ``model`` (``"quadratic"`` or ``"exponential"``) to y against x and give R²
    of y (None with fewer than four points, or y ≤ 0 for the exponential).

    Returns
    -------
    dict or None
        ``model``, ``equation``, ``coefficients`` (``[a0, a1, a2]`` or ``[a, b]``),
        ``r_squared``, ``n``.
    """
    if x.size < 4 or np.ptp(x) == 0:
        return None
    if model == "exponential":
        if np.any(y <= 0):
            return None
        lr = stats.linregress(x, np.log(y))
        coef = [float(np.exp(lr.intercept)), float(lr.slope)]
    else:
        coef = [float(c) for c in np.polynomial.polynomial.polyfit(x, y, 2)]
    fit: dict[str, Any] = {"model": model, "coefficients": coef, "n": int(x.size)}
    resid = y - evaluate_fit(fit, x)
    ss_tot = float(np.sum((y - y.mean()) ** 2))
    fit["r_squared"] = 1.0 - float(np.sum(resid**2)) / ss_tot if ss_tot > 0 else None
    return fit


def study_statistics(run: BatchRun) -> dict[str, Any]:
    """Every statistic of the run as a JSON-ready dict (the ``--stats`` file).

    Returns
    -------
    dict
        ``rows``, ``ok``, ``errors``; ``quantities`` (symbol, unit); ``extra_columns``
        (the numeric carried-through columns tested); ``groupings``: for each, ``name``,
        ``title``, ``groups`` (``label``, ``n``, per quantity and extra column ``n``,
        ``mean``, ``sd``, ``median``), ``t_tests`` (``groups``, ``quantity``, ``n``,
        ``t``, ``p``, ``df``) and ``ks_tests`` (``groups``, ``column``, ``n``,
        ``statistic``, ``p``); ``correlations`` with ϑCE (``quantity``, ``n``,
        ``pearson_r``, ``pearson_p``, ``spearman_rho``, ``spearman_p``, ``fit``).
    """
    with warnings.catch_warnings():
        # scipy warns about nearly identical data (one pelvis in every row, say); the
        # numbers are still what scipy computes, and the JSON carries them.
        warnings.simplefilter("ignore", RuntimeWarning)
        return _statistics(run)


def _statistics(run: BatchRun) -> dict[str, Any]:
    values = {k: _values(run, k) for k in QUANTITIES}
    extra = {k: np.array([np.nan if v is None else v for v in vs], dtype=float)
             for k, vs in numeric_extra_columns(run).items()}
    out: dict[str, Any] = {
        "rows": len(run.rows), "ok": run.n_ok, "errors": run.n_error,
        "quantities": {k: {"symbol": s, "unit": u} for k, (s, u) in QUANTITIES.items()},
        "extra_columns": list(extra), "groupings": [], "correlations": [],
        "tests": {"t_test": "scipy.stats.ttest_ind(equal_var=True), two-tailed",
                  "ks_test": "scipy.stats.ks_2samp, two-sided",
                  "sd": "sample standard deviation (n − 1)"},
    }
    for g in groupings(run):
        entry: dict[str, Any] = {"name": g.name, "title": g.title, "groups": [],
                                 "t_tests": [], "ks_tests": []}
        names = g.groups
        if len(names) > MAX_GROUPS:
            # Every pair of groups is tested: their number grows with its square.
            entry["skipped"] = (f"{len(names):,} groups; statistics by group are computed "
                                f"for at most {MAX_GROUPS}")
            out["groupings"].append(entry)
            continue
        labels = np.array(["" if x is None else x for x in g.labels], dtype=object)
        members = {name: labels == name for name in names}
        for name, m in members.items():
            grp: dict[str, Any] = {"label": name, "n": int(m.sum())}
            for k, v in {**values, **extra}.items():
                x = v[m]
                grp[k] = _describe(x[np.isfinite(x)])
            entry["groups"].append(grp)
        for a, b in combinations(g.groups, 2):
            for k, v in values.items():
                xa, xb = v[members[a]], v[members[b]]
                xa, xb = xa[np.isfinite(xa)], xb[np.isfinite(xb)]
                if xa.size < 2 or xb.size < 2:
                    continue
                t = stats.ttest_ind(xa, xb, equal_var=True)
                entry["t_tests"].append({"groups": [a, b], "quantity": k,
                                         "n": [int(xa.size), int(xb.size)],
                                         "t": _f(t.statistic), "p": _f(t.pvalue),
                                         "df": _f(t.df)})
            for k, v in extra.items():
                xa, xb = v[members[a]], v[members[b]]
                xa, xb = xa[np.isfinite(xa)], xb[np.isfinite(xb)]
                if xa.size < 1 or xb.size < 1:
                    continue
                ks = stats.ks_2samp(xa, xb)
                entry["ks_tests"].append({"groups": [a, b], "column": k,
                                          "n": [int(xa.size), int(xb.size)],
                                          "statistic": _f(ks.statistic), "p": _f(ks.pvalue)})
        out["groupings"].append(entry)
    ce = np.array([r.inputs.get("ce_deg", np.nan) if r.ok else np.nan for r in run.rows],
                  dtype=float)
    for k, v in values.items():
        m = np.isfinite(v) & np.isfinite(ce)
        x, y = ce[m], v[m]
        corr: dict[str, Any] = {"quantity": k, "x": "ce_deg", "n": int(m.sum()),
                                "pearson_r": None, "pearson_p": None,
                                "spearman_rho": None, "spearman_p": None,
                                "fit": fit_curve(x, y, FIT_MODELS[k]["model"])}
        if corr["fit"] is not None:
            corr["fit"]["equation"] = FIT_MODELS[k]["equation"]
        if x.size >= 3 and np.ptp(x) > 0 and np.ptp(y) > 0:
            pr = stats.pearsonr(x, y)
            sr = stats.spearmanr(x, y)
            corr.update(pearson_r=_f(pr.statistic), pearson_p=_f(pr.pvalue),
                        spearman_rho=_f(sr.statistic), spearman_p=_f(sr.pvalue))
        out["correlations"].append(corr)
    return out


def study_figures(run: BatchRun, statistics: dict[str, Any]) -> dict[str, Any]:
    """The figures of the study (matplotlib Figures by file stem): each result against
    ϑCE with its fitted curve (Daniel 2004 Figs. 5.20–5.22, plus R/W_B), and a histogram
    per group of each result and of the first :data:`MAX_EXTRA_FIGURES` numeric extra
    columns. Coloured by the ``group`` column (when it has at most :data:`MAX_GROUPS`
    groups), else by the ϑCE criterion."""
    from app.figures import study as fig

    gs = groupings(run)
    # a legend of a few colours (a criterion's split has two or three groups)
    colour_by = next(g for g in gs if len(g.groups) <= MAX_GROUPS)
    ce = np.array([r.inputs.get("ce_deg", np.nan) if r.ok else np.nan for r in run.rows],
                  dtype=float)
    fits = {c["quantity"]: c for c in statistics["correlations"]}
    out: dict[str, Any] = {}
    for k, (symbol, unit) in QUANTITIES.items():
        fit = fits[k]["fit"]
        curve = None
        if fit is not None:
            xs = np.linspace(np.nanmin(ce), np.nanmax(ce), 200)
            curve = (xs, evaluate_fit(fit, xs),
                     f"{fit['model']} fit, $R^2$ = {fit['r_squared']:.3f}"
                     if fit["r_squared"] is not None else f"{fit['model']} fit")
        out[f"{k}_vs_ce"] = fig.scatter_figure(
            ce, _values(run, k), colour_by.labels, symbol=symbol, unit=unit,
            curve=curve, group_title=colour_by.title)
    extra = numeric_extra_columns(run)
    for k, (symbol, unit) in QUANTITIES.items():
        out[f"{k}_histogram"] = fig.histogram_figure(
            _values(run, k), colour_by.labels, symbol=symbol, unit=unit,
            group_title=colour_by.title)
    for name, vals in list(extra.items())[:MAX_EXTRA_FIGURES]:
        arr = np.array([np.nan if v is None else v for v in vals], dtype=float)
        out[f"{_stem(name)}_histogram"] = fig.histogram_figure(
            arr, colour_by.labels, symbol=name, unit="", group_title=colour_by.title)
    return out


def _stem(name: str) -> str:
    stem = "".join(c if c.isalnum() or c in "-_" else "_" for c in name).strip("_")
    return f"column_{stem or 'x'}"
