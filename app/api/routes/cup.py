"""``POST /api/v1/cup``: the physiognomic cup (a cup with a fixed hole) against the intact
cup, for one force or an activity; nothing stored (docs/cup.md)."""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter
from starlette.concurrency import run_in_threadpool

from app.api.deps import CurrentUser
from app.api.errors import responses
from app.api.schemas import CupResponse
from app.schemas.cup import CupInputs
from app.services.cup import compute_activity, compute_force

__all__ = ["router"]

router = APIRouter(prefix="/api/v1", tags=["compute"])


def _run(inputs: CupInputs) -> dict[str, Any]:
    settings = inputs.settings()
    if inputs.force_pbw is not None:
        out = compute_force(inputs.force_pbw, settings)[1]
    else:
        assert inputs.activity is not None  # the schema wants exactly one
        act = inputs.activity
        out = compute_activity(act.t, act.force_pbw, settings)[1]
    return {"inputs": inputs.model_dump(mode="json", exclude_none=True), **out}


@router.post(
    "/cup",
    response_model=CupResponse,
    responses=responses(401, 422),
    summary="Cup with a fixed non-weight-bearing hole against the intact cup",
)
async def cup_endpoint(inputs: CupInputs, user: CurrentUser) -> dict[str, Any]:
    """Evaluate a cup with a hole fixed to the acetabulum (size ϑ0, centre ϑH from the
    cup's pole, azimuth φH from the medial meridian, degrees) against the intact cup, for
    one force on the femoral head (``force_pbw``, pelvic frame of Bergmann 2001, % body
    weight) or a whole activity (``activity``: ``t`` and ``force_pbw`` per sample), with
    the acetabular orientation β, γ [deg] and the radius r [mm] (docs/cup.md).

    One force: ``result`` with ``intact`` and ``with_hole`` (p_max/W_B, pole Θ_a, Φ_a) and
    the relative change. An activity: ``samples`` of the same shape, ``maxima`` and
    ``invalid_samples``; a sample outside the validity has ``valid`` false with
    ``reason`` and ``message``. 422 with ``detail: [{loc, msg}]`` names a field out of
    its range (unit and allowed range in ``msg``); 422 with ``detail: {reason, message}``
    says that the cup (a hole beyond the rim) or the one force lies outside the model's
    validity (e.g. ``hole_crosses_loaded_border``).
    """
    if inputs.activity is None:  # one force: a few milliseconds
        return _run(inputs)
    return await run_in_threadpool(_run, inputs)
