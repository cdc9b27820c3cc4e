"""One hip, from radiograph to reading: the reduction model, the contact stress, the
necrosis model and the clinical classification chained together (docs/models.md §2–5).
"""

from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, DTypeLike

import hipmodel._jit as _jit
from hipmodel._jit import INPUT_NAMES
from hipmodel._kernel import BATCH_REASONS, Scratch, allocate, solve_block
from hipmodel._scalar import contact_stress_frontal_scalar, resultant_force_scalar
from hipmodel.force import ForceResult, resultant_force
from hipmodel.indices import GRAVITY, Classification, read_hip
from hipmodel.necrosis import NecrosisResult, necrosis_stress
from hipmodel.stress import StressResult, contact_stress, contact_stress_frontal, frontal_force
from hipmodel.validation import PARAMETERS, ModelDomainError, check_range

__all__ = ["NecroticCap", "HipAnalysis", "BatchResult", "BatchStress", "BATCH_REASONS",
           "analyse_hip", "analyse_force", "analyse_batch"]


@dataclass(frozen=True)
class NecroticCap:
    """Necrotic, non-weight-bearing cap of the femoral head (§4).

    Attributes
    ----------
    theta : float
        Polar angle of the cap centre from the vertical ϑN [rad].
    phi : float
        Azimuth of the cap centre φN, 0 medial, π/2 anterior, π lateral [rad].
    radius : float
        Angular radius ϑ0 [rad].
    """

    theta: float
    phi: float
    radius: float


@dataclass(frozen=True)
class HipAnalysis:
    """Everything the product reports about one hip.

    Attributes
    ----------
    R : ndarray, shape (3,)
        Resultant force R/W_B, model frame [1] (with its small y part when it comes from
        the reduction model; the stress uses the frontal-plane force |R|, ϑR).
    theta_R : float
        Inclination of R from the vertical, positive laterally [rad].
    force : ForceResult or None
        Reduction-model details (None when the force was given).
    stress : StressResult
        Intact contact stress, normalised (p/W_B [m⁻²], G_p/W_B [m⁻³]).
    necrosis : NecrosisResult or None
        Stress with the necrotic cap, when a cap was given.
    classification : Classification
        Clinical reading of the hip as it is: with a necrotic cap, of the necrotic head
        (``basis == "necrosis"``; incomplete when the necrosis lies outside its model's
        validity), else of the intact head.
    classification_intact : Classification or None
        Reading of the intact head when a cap was given (None without a cap).
    body_weight : float or None
        Body weight W_B [N].
    radius : float
        Femoral head radius [m].
    theta_ce : float
        Centre-edge angle [rad].
    stress_message : str or None
        Why the contact-stress model gives no number for this hip, in plain words (None
        when ``stress.valid``; only with ``strict=False``).
    """

    R: np.ndarray
    theta_R: float
    force: ForceResult | None
    stress: StressResult
    necrosis: NecrosisResult | None
    classification: Classification
    body_weight: float | None
    radius: float
    theta_ce: float
    classification_intact: Classification | None = None
    stress_message: str | None = None

    @property
    def stress_valid(self) -> bool:
        """Whether the contact-stress model describes the hip (its numbers are given)."""
        return bool(np.all(self.stress.valid))


def _stress(R, theta_R, force, r, theta_ce, R_model, fast, strict):
    """Intact stress, and why it is not valid (plain words) when ``strict`` is false."""
    if R_model is not None:  # frontal-plane force of the reduction model
        if fast:
            check_range("ce_deg", theta_ce)
            check_range("r_mm", r)
            stress = contact_stress_frontal_scalar(float(force.magnitude), theta_R,
                                                   theta_ce, r)
            if stress is not None:
                return stress, None

        def run(strict_):
            return contact_stress_frontal(float(force.magnitude), theta_R, theta_ce, r,
                                          strict=strict_)
    else:
        def run(strict_):
            return contact_stress(R, theta_ce, r, strict=strict_)
    try:  # the vectorised code explains an invalid case
        return run(True), None
    except ModelDomainError as exc:
        if strict:
            raise
        return run(False), exc.plain or str(exc)


def _invalid_necrosis(message: str) -> NecrosisResult:
    """The necrotic head of a hip whose intact head the stress model cannot describe."""
    return NecrosisResult(None, False, "intact_stress_not_evaluable", message)


def _finish(R, theta_R, force, r, theta_ce, body_mass, cap, R_model=None, fast=False,
            strict=True):
    weight = None
    if body_mass is not None:
        check_range("weight_kg", body_mass)
        weight = float(body_mass) * GRAVITY
    stress, message = _stress(R, theta_R, force, r, theta_ce, R_model, fast, strict)
    nec = None
    if cap is not None:
        if message is not None:
            nec = _invalid_necrosis(message)
        else:
            if R is None:
                R = frontal_force(float(force.magnitude), theta_R)
            nec = necrosis_stress(R, theta_ce, r, cap.theta, cap.phi, cap.radius)
    nec_values = None
    if nec is not None:
        ok = nec.valid and nec.stress is not None
        nec_values = (float(nec.stress.gradient_index) if ok else None,
                      float(nec.stress.p_max) if ok else None, nec.message)
    ok = message is None
    reading, intact_reading = read_hip(float(np.degrees(theta_ce)),
                                       float(stress.gradient_index) if ok else None,
                                       float(stress.p_max) if ok else None,
                                       weight, necrosis=nec_values, reason=message)
    R_out = R if R_model is None else R_model
    return HipAnalysis(R_out, float(theta_R), force, stress, nec, reading, weight, float(r),
                       float(theta_ce), intact_reading, message)


def analyse_hip(
    l: float,
    C: float,
    H: float,
    z: float,
    x: float,
    r: float,
    theta_ce: float,
    *,
    body_mass: float | None = None,
    cap: NecroticCap | None = None,
    strict: bool = True,
) -> HipAnalysis:
    """Analyse one hip from its radiograph parameters.

    Parameters
    ----------
    l, C, H, z, x : float
        Interhip distance, pelvic width, pelvic height, trochanter z and x [m]
        (see :func:`hipmodel.force.resultant_force`).
    r : float
        Femoral head radius [m].
    theta_ce : float
        Centre-edge angle [rad].
    body_mass : float, optional
        Body mass [kg]; gives stresses in Pa and the peak-stress criterion.
    cap : NecroticCap, optional
        Necrotic cap of the femoral head.
    strict : bool, optional
        Raise :class:`ModelDomainError` when the contact-stress model cannot describe
        the hip (force at or beyond the rim, weight-bearing area too small). If false,
        such a hip still gets its force and a reading: the stress is NaN with
        ``stress.valid`` false, ``stress_message`` says why in plain words and the
        stress criteria are not evaluated (the reading is incomplete). A hip outside
        the reduction model (negative muscle-group tension) raises either way: it has
        no force.

    Returns
    -------
    HipAnalysis

    Raises
    ------
    InputRangeError, ModelDomainError

    Examples
    --------
    Hip A of Daniel 2004, Tab. 5.5:

    >>> a = analyse_hip(0.1991, 0.0609, 0.1431, 0.0606, 0.0174, 0.0225, np.radians(32))
    >>> round(float(a.force.magnitude), 2)
    2.77
    """
    # One hip of plain numbers takes the float fast path (~10× faster, the same bits);
    # anything else, and every invalid case, the vectorised code.
    fast = all(isinstance(v, float | int) for v in (l, C, H, z, x, r, theta_ce))
    force = None
    if fast:
        for name, v in zip(("l_mm", "c_mm", "h_mm", "z_mm", "x_mm"), (l, C, H, z, x),
                           strict=True):
            check_range(name, v)
        force = resultant_force_scalar(float(l), float(C), float(H), float(z), float(x))
        r, theta_ce = float(r), float(theta_ce)
    if force is None:
        force = resultant_force(l, C, H, z, x)
    # HIPSTRESS applies the cosine model in the frontal plane: |R| inclined by ϑR. The
    # small posterior part R_y (≈3 % of |R|) is not carried over, as in the published
    # method; this is what reproduces Θ of Tab. 5.5 within 0.1°. The frontal force
    # vector is built by _finish when the necrosis model needs it.
    return _finish(None, float(force.theta_R), force, r, theta_ce, body_mass, cap,
                   force.R, fast, strict)


def analyse_force(
    R: float,
    theta_R: float,
    r: float,
    theta_ce: float,
    *,
    body_mass: float | None = None,
    cap: NecroticCap | None = None,
    strict: bool = True,
) -> HipAnalysis:
    """Stress and reading from a known (published or measured) frontal-plane force.

    Parameters
    ----------
    R : float
        |R|/W_B [1].
    theta_R : float
        Inclination from the vertical, positive laterally [rad].
    r, theta_ce, body_mass, cap, strict
        As for :func:`analyse_hip`.

    Returns
    -------
    HipAnalysis
    """
    check_range("force_bw", R)
    check_range("theta_r_deg", theta_R)
    return _finish(frontal_force(R, theta_R), theta_R, None, r, theta_ce, body_mass, cap,
                   strict=strict)


@dataclass(frozen=True)
class BatchStress:
    """Intact contact stress of many hips (:class:`~hipmodel.stress.StressResult`'s
    fields, with the reason of an invalid hip as a one-byte code).

    Attributes
    ----------
    pole, pole_theta, pole_phi, theta_a, p0, p_max, gradient_index, functional_angle,
    pole_in_weight_bearing_area, valid
        As in :class:`~hipmodel.stress.StressResult` (normalised: p/W_B [m⁻²],
        G_p/W_B [m⁻³]; angles [rad]).
    reason_code : ndarray of uint8
        Why a hip is not valid, as an index into :data:`BATCH_REASONS`: 0 valid, 1
        ``"force_outside_acetabulum"``, 2 ``"weight_bearing_area_too_small"``, 3
        ``"negative_group_tension"`` (no force, so no stress either).
    """

    pole: np.ndarray
    pole_theta: np.ndarray
    pole_phi: np.ndarray
    theta_a: np.ndarray
    p0: np.ndarray
    p_max: np.ndarray
    gradient_index: np.ndarray
    functional_angle: np.ndarray
    pole_in_weight_bearing_area: np.ndarray
    valid: np.ndarray
    reason_code: np.ndarray

    @property
    def reason(self) -> np.ndarray:
        """The reasons as text, as :class:`~hipmodel.stress.StressResult` has them
        (``""`` where valid); built on each access (29 characters, 116 B per hip)."""
        return _REASON_TEXT[self.reason_code]


_REASON_TEXT = np.array(BATCH_REASONS)


@dataclass(frozen=True)
class BatchResult:
    """Force and intact stress of many hips at once (NaN where not valid).

    Attributes
    ----------
    force : ForceResult
    stress : BatchStress
    valid : ndarray of bool
        Both models valid for the hip.
    """

    force: ForceResult
    stress: BatchStress
    valid: np.ndarray


# Hips per numpy-kernel call: its ~400 in-place ufunc calls hold the GIL between them,
# so blocks must be large enough for two threads to overlap (8192: two threads slower
# than one; 32768: ×1.35 over one thread, quiet 2-CPU machine), and its work buffers
# small enough for the cache (65536 was slower again).
_KERNEL_BLOCK = 32768
# Up to this many hips, the one-hip float path per hip (same bits) beats the numpy
# kernel's fixed cost.
_SMALL = 8
# Below this many hips the compiled kernel runs in the calling thread (a thread pool
# costs ~100 µs; the kernel does ~5 hips per µs).
_JIT_THREADED = 50_000
_INPUT_NAMES = INPUT_NAMES
_ENGINES = ("auto", "numba", "numpy")
# Default threads: one per core, at most 4 (os.cpu_count costs ~30 µs a call here).
_WORKERS = min(4, os.cpu_count() or 1)


def _within(name: str, lo: float, hi: float) -> bool:
    """Whether [lo, hi] (SI; NaN fails) lies within the range of ``name``, with the
    tolerance of :func:`~hipmodel.validation.check_range` (which then explains)."""
    p = PARAMETERS[name]
    tol = 1e-9 * max(abs(p.minimum), abs(p.maximum), 1.0)
    # Division by a positive factor is monotonic: min(v)/f = min(v/f).
    return p.minimum - tol <= lo / p.si_factor and hi / p.si_factor <= p.maximum + tol


def _small_batch(flat):
    """The one-hip float path hip by hip (None if a hip is outside a model)."""
    rows = [f.tolist() for f in flat]
    fo, so = allocate(len(rows[0]), np.dtype(np.float64))
    for i, (l, C, H, z, x, r, ce) in enumerate(zip(*rows, strict=True)):
        force = resultant_force_scalar(l, C, H, z, x)
        if force is None:
            return None
        stress = contact_stress_frontal_scalar(float(force.magnitude), float(force.theta_R),
                                               ce, r)
        if stress is None:
            return None
        for k in fo:
            fo[k][i] = getattr(force, k)
        for k in so:
            if k != "reason_code":  # zero-filled: valid
                so[k][i] = getattr(stress, k)
    return fo, so


def _flat(values):
    """The seven inputs as flat contiguous float64 arrays of one length, and the shape."""
    arrays = [np.asarray(v, dtype=np.float64) for v in values]
    shape = arrays[0].shape
    if len(shape) == 1 and all(a.shape == shape and a.flags.c_contiguous for a in arrays):
        return arrays, shape  # the common case, without copies or new views
    arrays = np.broadcast_arrays(*arrays)
    shape = arrays[0].shape
    return [np.ascontiguousarray(a).reshape(-1) for a in arrays], shape


def analyse_batch(
    l: ArrayLike, C: ArrayLike, H: ArrayLike, z: ArrayLike, x: ArrayLike, r: ArrayLike,
    theta_ce: ArrayLike, *, block: int = 16384, workers: int | None = None,
    dtype: DTypeLike = np.float64, engine: str = "auto",
) -> BatchResult:
    """Vectorised force and stress for arrays of hips (population studies).

    Parameters are as for :func:`analyse_hip`, as broadcastable arrays. Hips outside
    a model's validity are NaN and ``valid`` is False for them (``stress.reason_code``
    says why); inputs outside their physiological range raise, as everywhere. The work
    is spread over ``workers`` threads, by default one per core, at most 4.

    ``engine`` chooses the kernel: ``"numba"`` the compiled one of
    :mod:`hipmodel._jit` (hip by hip, without the GIL), ``"numpy"`` the single-pass
    numpy kernel of :mod:`hipmodel._kernel` (in blocks of ``block`` hips), ``"auto"``
    (default) numba when it is installed and works, else numpy. Both write into the
    preallocated outputs.

    ``dtype`` is ``float64`` (default) or ``float32`` (half the memory of the numbers).
    In float64 the numpy engine gives results identical to those of
    :func:`analyse_hip` hip by hip, and the numba engine equals them within 1e-12
    (sin, cos, atan2 of the C library). In float32 the numba engine rounds its float64
    results (≤ 6e-8 relative, the same validity); the numpy engine computes in float32:
    |R|, p0, p_max, ϑ_F within 1e-5 relative of float64, angles within 1e-6 rad, see
    :mod:`hipmodel._kernel` (a hip within float32 round-off of a validity limit may be
    classified differently).
    """
    dt = np.dtype(dtype)
    if dt != np.float64 and dt != np.float32:
        raise ValueError(f"dtype must be float64 or float32, not {dt}")
    if engine not in _ENGINES:
        raise ValueError(f"engine must be one of {', '.join(_ENGINES)}, not {engine!r}")
    flat, shape = _flat((l, C, H, z, x, r, theta_ce))
    n = flat[0].size
    hips = _jit.kernel() if engine != "numpy" else None
    if engine == "numba" and hips is None:
        raise RuntimeError("engine='numba' needs numba installed and working")
    if hips is not None:
        fo, so, valid = _jit_batch(hips, flat, n, dt, workers)
    else:
        fo, so = _numpy_batch(flat, n, dt, block, workers)
        valid = fo["valid"] & so["valid"]
    if len(shape) != 1:
        fo = {k: v.reshape(shape + v.shape[1:]) for k, v in fo.items()}
        so = {k: v.reshape(shape + v.shape[1:]) for k, v in so.items()}
        valid = valid.reshape(shape)
    return BatchResult(ForceResult(**fo), BatchStress(**so), valid)


def _raise_range(flat) -> None:
    """Raise the InputRangeError of the first input (in parameter order) out of range."""
    for name, v in zip(_INPUT_NAMES, flat, strict=True):
        check_range(name, v)
    raise AssertionError("an input failed the kernel's range check only")  # pragma: no cover


def _jit_batch(hips, flat, n, dt, workers):
    """The compiled kernel over the hips, in one or ``workers`` threads."""
    e = np.empty
    fo = {"R": e((n, 3), dt), "magnitude": e(n, dt), "theta_R": e(n, dt),
          "tensions": e((n, 3), dt), "muscle_forces": e((n, 9), dt),
          "valid": e(n, np.bool_)}
    so = {"pole": e((n, 3), dt), "pole_theta": e(n, dt), "pole_phi": e(n, dt),
          "theta_a": e(n, dt), "p0": e(n, dt), "p_max": e(n, dt),
          "gradient_index": e(n, dt), "functional_angle": e(n, dt),
          "pole_in_weight_bearing_area": e(n, np.bool_), "valid": e(n, np.bool_),
          "reason_code": e(n, np.uint8)}
    valid = e(n, np.bool_)
    args = (*flat, _jit.BOUNDS)
    outs = (*fo.values(), *so.values(), valid)
    parts = max(1, min(workers or _WORKERS, n // (_JIT_THREADED // 2)))
    if parts == 1:
        bad = hips(*args, 0, n, _TOL, *outs)
    else:
        cuts = [n * k // parts for k in range(parts + 1)]
        with ThreadPoolExecutor(parts) as pool:
            bad = max(pool.map(lambda k: hips(*args, cuts[k], cuts[k + 1], _TOL, *outs),
                               range(parts)))
    if bad >= 0:
        _raise_range(flat)
    return fo, so, valid


_TOL = 1e-10  # Newton tolerance of the pole equation [rad], as stress.pole_angle


def _numpy_batch(flat, n, dt, block, workers):
    """The numpy kernel: one-hip float path for a few hips, else blocks in threads."""
    if n <= _SMALL:
        for name, v in zip(_INPUT_NAMES, flat, strict=True):
            vals = v.tolist()
            if vals and not _within(name, min(vals), max(vals)):
                check_range(name, v)  # raises with the explanation
        if dt == np.float64 and n:
            out = _small_batch(flat)
            if out is not None:
                return out
    return _kernel_batch(flat, n, dt, block, workers)


def _kernel_batch(flat, n, dt, block, workers):
    """Range checks and the numpy kernel over blocks of hips, in threads, in place."""
    fo, so = allocate(n, dt)
    chunk = max(1, min(block, _KERNEL_BLOCK))
    starts = list(range(0, n, chunk))
    workers = max(1, min(workers or _WORKERS, len(starts)))
    failed: list[bool] = []

    def run(w: int) -> None:
        scratch = Scratch(min(n, chunk), dt)
        for s in starts[w::workers]:
            if failed:
                return
            sl = slice(s, min(n, s + chunk))
            if not all(_within(name, float(a[sl].min()), float(a[sl].max()))
                       for name, a in zip(_INPUT_NAMES, flat, strict=True)):
                failed.append(True)
                return
            solve_block(flat, fo, so, sl, scratch, dt)

    if workers > 1:
        with ThreadPoolExecutor(workers) as pool:
            list(pool.map(run, range(workers)))
    else:
        run(0)
    if failed:  # the first out-of-range input, explained as check_range does
        _raise_range(flat)
    return fo, so
