"""``POST /api/v1/compute``: inputs → results, nothing stored."""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter

from app.api.deps import CurrentUser
from app.api.errors import responses
from app.api.schemas import ComputeResponse
from app.schemas.inputs import HipInputs
from app.services.analyses import compute_only

__all__ = ["router"]

router = APIRouter(prefix="/api/v1", tags=["compute"])


@router.post(
    "/compute",
    response_model=ComputeResponse,
    responses=responses(401, 422),
    summary="Compute force and contact stress without storing anything",
)
async def compute_endpoint(inputs: HipInputs, user: CurrentUser) -> dict[str, Any]:
    """Run the reduction model and the contact-stress model for one hip.

    Returns the validated inputs and the results (``force.R_bw``, ``stress.pmax_bw`` ...,
    the same keys as ``hipstress analyse --json``). 422 with ``detail: [{loc, msg}]`` names
    a field out of its range (unit and allowed range in ``msg``); 422 with
    ``detail: {reason, message}`` says that the reduction model cannot balance the pelvis
    (no force). A hip the contact-stress model cannot describe is answered 200: its force,
    ``stress.valid`` false with the reason (every stress value null) and an incomplete
    reading (``classification.complete`` false).
    """
    # Pure CPU work of about a millisecond: a worker thread would only add hand-overs.
    return {"inputs": inputs.model_dump(mode="json"), "results": compute_only(inputs)}
