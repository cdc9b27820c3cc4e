"""Today's (before issue 14) analyse_batch, kept for the side-by-side figures of
bench_core.py: blocks through the public vectorised functions resultant_force and
contact_stress_frontal, results concatenated. (Those two functions are unchanged by
issue 14; if they change, copy them here.)"""

from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor

import numpy as np

from hipmodel.analysis import BatchResult
from hipmodel.force import ForceResult, resultant_force
from hipmodel.stress import StressResult, contact_stress_frontal
from hipmodel.validation import check_range


def _batch_block(args):  # type: ignore[no-untyped-def]
    l, C, H, z, x, r, ce = args
    force = resultant_force(l, C, H, z, x, strict=False, chunk=l.size)
    R = np.where(force.valid, force.magnitude, 1.0)
    stress = contact_stress_frontal(R, np.where(force.valid, force.theta_R, 0.1), ce, r,
                                    strict=False)
    return force, stress


def analyse_batch_reference(l, C, H, z, x, r, theta_ce, *, block=16384,  # type: ignore[no-untyped-def]
                            workers=None):
    """analyse_batch as of commit e03c195."""
    arrays = np.broadcast_arrays(
        *(np.asarray(v, dtype=float) for v in (l, C, H, z, x, r, theta_ce))
    )
    for name, v in zip(("l_mm", "c_mm", "h_mm", "z_mm", "x_mm", "r_mm", "ce_deg"), arrays,
                       strict=True):
        check_range(name, v)
    shape = arrays[0].shape
    flat = [np.ascontiguousarray(a).ravel() for a in arrays]
    n = flat[0].size
    blocks = [tuple(f[s:s + block] for f in flat) for s in range(0, max(n, 1), block)]
    if workers is None:
        workers = min(4, os.cpu_count() or 1)
    if workers > 1 and len(blocks) > 1:
        with ThreadPoolExecutor(workers) as pool:
            parts = list(pool.map(_batch_block, blocks))
    else:
        parts = [_batch_block(b) for b in blocks]

    def cat(objs, name):  # type: ignore[no-untyped-def]
        return np.concatenate([getattr(o, name) for o in objs]).reshape(
            shape + getattr(objs[0], name).shape[1:])

    forces = [p[0] for p in parts]
    stresses = [p[1] for p in parts]
    force = ForceResult(**{f: cat(forces, f) for f in ForceResult.__dataclass_fields__})
    stress = StressResult(**{f: cat(stresses, f) for f in StressResult.__dataclass_fields__})
    return BatchResult(force, stress, force.valid & stress.valid)
