"""``POST /api/v1/compute``: inputs → results, nothing stored."""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter
from starlette.concurrency import run_in_threadpool

from app.api.deps import CurrentUser
from app.api.errors import responses
from app.api.schemas import ComputeRequest, ComputeResponse
from app.schemas.inputs import HipInputs
from app.services.analyses import compute_only
from app.services.uncertainty import uncertainty_dict

__all__ = ["router"]

router = APIRouter(prefix="/api/v1", tags=["compute"])


@router.post(
    "/compute",
    response_model=ComputeResponse,
    responses=responses(401, 422),
    summary="Compute force and contact stress without storing anything",
)
async def compute_endpoint(body: ComputeRequest, user: CurrentUser) -> dict[str, Any]:
    """Run the reduction model and the contact-stress model for one hip.

    Returns the validated inputs and the results (``force.R_bw``, ``stress.pmax_bw`` ...,
    the same keys as ``hipstress analyse --json``). 422 with ``detail: [{loc, msg}]`` names
    a field out of its range (unit and allowed range in ``msg``); 422 with
    ``detail: {reason, message}`` says that the reduction model cannot balance the pelvis
    (no force). A hip the contact-stress model cannot describe is answered 200: its force,
    ``stress.valid`` false with the reason (every stress value null) and an incomplete
    reading (``classification.complete`` false).

    ``results.uncertainty``: how certain the results are over plausible measurements of
    the same hip (``uncertainty.sigma`` overrides the default standard uncertainty of an
    input; docs/uncertainty.md): 95 % ``intervals``, the ``probabilities`` of each
    category of each criterion, each input's ``shares`` of the variance of p_max and
    whether the reading is ``robust``. The same request gives the same numbers.
    """
    inputs = HipInputs.model_validate(body.model_dump(exclude={"uncertainty"}))
    results = compute_only(inputs)
    sigma = (body.uncertainty.sigma.model_dump(exclude_none=True)
             if body.uncertainty is not None else None)
    try:
        # Some ten thousand hips in numpy (tens of ms): off the event loop.
        results["uncertainty"] = await run_in_threadpool(
            uncertainty_dict, inputs.model_dump(), sigma)
    except ValueError as exc:  # uncertainties reaching beyond the physiological ranges
        results["uncertainty"] = None
        results["uncertainty_error"] = str(exc)
    return {"inputs": inputs.model_dump(mode="json"), "results": results}
