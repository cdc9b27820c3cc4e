"""Running a batch: the rows of a block validated column by column, the intact hips
computed together by :func:`hipmodel.analyse_batch`, the others through the one-hip path
:func:`app.services.compute.compute`."""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np

from app.schemas.inputs import HipInputs
from app.services.batch.columns import _KNOWN, _NECROSIS, OPTIONAL, REQUIRED
from app.services.batch.parsing import _column, _hint, _text
from app.services.batch.reading import Table, _blank
from app.services.batch.rows import BatchRow, BatchRun
from hipmodel import ModelDomainError, analyse_batch
from hipmodel.indices import GRAVITY, read_hip
from hipmodel.validation import PARAMETERS

_MM = 1e-3
_CHUNK = 10_000
_STRESS_KEYS = ("pole_theta_deg", "pmax_bw", "gradient_index_bw", "functional_angle_deg",
                "pmax_mpa")


def hip_inputs(inputs: dict[str, float], side: str | None = None) -> HipInputs:
    """The :class:`HipInputs` of a row's parsed inputs and side (what the form would
    build)."""
    data: dict[str, Any] = {k: inputs[k] for k in (*REQUIRED, "weight_kg") if k in inputs}
    if side is not None:
        data["side"] = side
    if all(k in inputs for k in _NECROSIS):
        data["necrosis"] = {"theta_deg": inputs["necrosis_theta_deg"],
                            "phi_deg": inputs["necrosis_phi_deg"],
                            "size_deg": inputs["necrosis_size_deg"]}
    return HipInputs.model_validate(data)


def _one_hip(r: BatchRow) -> None:
    """The one-hip path (necrosis, or a hip the vectorised model marks invalid)."""
    from app.services.compute import compute
    from app.services.readings import summary

    try:
        results = compute(hip_inputs(r.inputs))
    except ModelDomainError as exc:
        r.status, r.error, r.error_field = "error", str(exc), exc.reason
        return
    head = summary(results)
    r.values = {"R_bw": head["R_bw"], "theta_R_deg": head["theta_R_deg"]}
    r.values.update({k: head.get(k) for k in _STRESS_KEYS})
    c = results["classification"]
    r.reading, r.basis = c["overall"], c["basis"]
    r.criteria = {k["name"]: k["category"] for k in c["criteria"]}
    nec = results.get("necrosis_stress")
    if head.get("stress_message"):  # computed, the stress criteria not evaluated
        r.note = str(head["stress_message"])
    elif nec is not None and not nec.get("valid"):
        r.note = str(nec.get("message"))


def _vectorised(rows: list[BatchRow], cols: dict[str, np.ndarray],
                weight: np.ndarray) -> list[BatchRow]:
    """Force, stress and reading of intact hips at once (``cols``: their inputs);
    returns the rows the model marks invalid (for the one-hip path, which explains
    why)."""
    if not rows:
        return []
    theta_ce = np.radians(cols["ce_deg"])  # == math.radians of compute(), bit for bit
    # The numpy engine: the bits of analyse_hip (the compiled one differs in the last
    # bit of sin/cos), so that a row equals `hipstress analyse --json` exactly.
    b = analyse_batch(cols["l_mm"] * _MM, cols["c_mm"] * _MM, cols["h_mm"] * _MM,
                      cols["z_mm"] * _MM, cols["x_mm"] * _MM, cols["r_mm"] * _MM, theta_ce,
                      engine="numpy")
    weight_n = weight * GRAVITY  # NaN without a body mass
    R = b.force.magnitude.tolist()
    th = np.degrees(b.force.theta_R).tolist()
    pole = np.degrees(b.stress.pole_theta).tolist()
    pmax = b.stress.p_max.tolist()
    gp = b.stress.gradient_index.tolist()
    fa = np.degrees(b.stress.functional_angle).tolist()
    mpa = (b.stress.p_max * weight_n / 1e6).tolist()
    wn = weight_n.tolist()
    ce_read = np.degrees(theta_ce).tolist()  # what analyse_hip hands to the reading
    valid = b.valid.tolist()
    invalid = []
    for i, r in enumerate(rows):
        if not valid[i]:
            invalid.append(r)
            continue
        w = None if math.isnan(wn[i]) else wn[i]
        reading, _ = read_hip(ce_read[i], gp[i], pmax[i], w)
        r.values = {"R_bw": R[i], "theta_R_deg": th[i], "pole_theta_deg": pole[i],
                    "pmax_bw": pmax[i], "gradient_index_bw": gp[i],
                    "functional_angle_deg": fa[i], "pmax_mpa": None if w is None else mpa[i]}
        r.reading, r.basis = reading.overall, reading.basis
        r.criteria = {c.name: c.category for c in reading.criteria}
    return invalid


def _inputs_of(table: Table) -> list[str]:
    """The input columns the file has, in the order of :data:`REQUIRED` + :data:`OPTIONAL`
    (and ``side`` last)."""
    return [k for k in (*REQUIRED, *OPTIONAL, "side") if k in table.columns]


def _run_chunk(table: Table, chunk: list[tuple[int, list[Any]]]) -> list[BatchRow]:
    index = {c: i for i, c in enumerate(table.columns) if c}
    extra_idx = [i for i, c in enumerate(table.columns) if c and c not in _KNOWN]
    given_idx = [index[k] for k in _inputs_of(table)]
    width = len(table.columns)
    grid = [cells if len(cells) >= width else cells + [None] * (width - len(cells))
            for _, cells in chunk]
    n = len(grid)

    def text(name: str) -> list[str | None]:
        return [_text(g[index[name]]) for g in grid] if name in index else [None] * n

    rows = [BatchRow(number, ident, group) for (number, _), ident, group
            in zip(chunk, text("identifier"), text("group"), strict=True)]
    errors: list[list[tuple[str, str]]] = [[] for _ in range(n)]
    for i, (r, side) in enumerate(zip(rows, text("side"), strict=True)):
        if side is not None:
            r.side = side.lower()
            if r.side not in ("left", "right"):
                r.side = None
                errors[i].append(("side", "side (analysed hip) must be left or right, "
                                          f"or empty; {side[:20]!r} was given"))
    values: dict[str, np.ndarray] = {}
    present: dict[str, np.ndarray] = {}
    for name in (*REQUIRED, *OPTIONAL):
        if name not in index:
            values[name] = np.full(n, np.nan)
            present[name] = np.zeros(n, dtype=bool)
            blank = np.ones(n, dtype=bool)
            messages: dict[int, str] = {}
        else:
            j = index[name]
            values[name], blank, messages = _column(name, [g[j] for g in grid])
            present[name] = ~blank
        for i, m in messages.items():
            errors[i].append((name, m))
        if name in REQUIRED:
            p = PARAMETERS[name]
            for i in np.flatnonzero(blank).tolist():
                errors[i].append((name, f"{name} ({p.label}) is required ({_hint(name)})"))
    given = np.stack([present[k] for k in _NECROSIS])
    partial = given.any(axis=0) & ~given.all(axis=0)
    for i in np.flatnonzero(partial).tolist():
        errors[i] += [(k, f"{k} is missing: give all three necrosis values, or none")
                      for k in _NECROSIS if not present[k][i]]
    good = np.array([not e for e in errors], dtype=bool)
    lists = {k: v.tolist() for k, v in values.items()}
    names = (*REQUIRED, *OPTIONAL)
    given_rows = np.stack([present[k] for k in names], axis=1).tolist()
    for i, r in enumerate(rows):
        g = grid[i]
        r.given = [None if _blank(g[j]) else g[j] for j in given_idx]
        if extra_idx:
            r.extra = [None if _blank(g[j]) else g[j] for j in extra_idx]
        bad = {k for k, _ in errors[i]}
        r.inputs = {k: lists[k][i] for k, has in zip(names, given_rows[i], strict=True)
                    if has and k not in bad}
        if bad:
            r.status, r.error_field = "error", errors[i][0][0]
            r.error = "; ".join(m for _, m in errors[i])
    necrotic = good & given.all(axis=0)
    intact = np.flatnonzero(good & ~necrotic)
    cols = {k: values[k][intact] for k in REQUIRED}
    weight = np.where(present["weight_kg"], values["weight_kg"], np.nan)[intact]
    invalid = _vectorised([rows[i] for i in intact.tolist()], cols, weight)
    for r in invalid + [rows[i] for i in np.flatnonzero(necrotic).tolist()]:
        _one_hip(r)
    return rows


def run_batch(table: Table, *,
              progress: Callable[[int, int], None] | None = None) -> BatchRun:
    """Analyse every row of ``table``.

    Parameters
    ----------
    table : Table
        From :func:`read_table`.
    progress : callable, optional
        Called as ``progress(rows_done, rows_total)`` after each block of rows.

    Returns
    -------
    BatchRun
        One row per data row of the table, in the same order.
    """
    extra = [c for c in table.columns if c and c not in _KNOWN]
    rows: list[BatchRow] = []
    total = len(table.rows)
    for start in range(0, total, _CHUNK):
        rows += _run_chunk(table, table.rows[start:start + _CHUNK])
        if progress is not None:
            progress(len(rows), total)
    return BatchRun(rows, _inputs_of(table), extra)
