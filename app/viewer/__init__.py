"""Interactive 3D stress viewer: pure scene description and its viser serving.

- :mod:`app.viewer.scene` builds a :class:`~app.viewer.scene.StressScene` from the
  stored inputs and results (mesh, per-vertex colours, rim, force, pole, axes, legend);
  :mod:`app.viewer.mesh` holds the sphere's triangulation and glTF encoding,
  :mod:`app.viewer.colours` the colour map, vertex colours and legend HTML.
- :mod:`app.viewer.musculoskeletal` builds the muscle-model scene
  (:class:`~app.viewer.musculoskeletal.MuscleScene`: the Delp 1990 pelvis and femur
  registered and scaled to the patient, muscle tubes, R of an optimisation criterion).
- :mod:`app.viewer.activity` animates a measured force series (R and the stress map per
  sample, normal or dysplastic orientation, Play/Pause) kept by the activity page.
- :mod:`app.viewer.service` runs the private viser server and gives each authorised
  browser connection its own scene (:mod:`app.viewer.views`: the controls of the
  stress and muscle scenes; :mod:`app.viewer.drawing`: the stress scene's nodes, shared
  with the exported ``.viser`` file); :mod:`app.api.routes.viewer` relays the websocket.
- :mod:`app.viewer.preview` draws the static picture of the sphere from the viewer's
  initial camera that the result page shows until the 3D view has drawn.

:func:`lifespan_hooks` is what :func:`app.main.create_app` calls to start and stop the
service with the application.
"""

from __future__ import annotations

import contextlib
import logging
from collections.abc import AsyncIterator, Callable
from typing import Any

from starlette.concurrency import run_in_threadpool

from app.viewer.scene import SceneOptions, StressScene, build_stress_scene
from app.viewer.service import SceneRequest, ViewerService, service_for

__all__ = [
    "SceneOptions",
    "SceneRequest",
    "StressScene",
    "ViewerService",
    "build_stress_scene",
    "lifespan_hooks",
    "service_for",
]

_log = logging.getLogger("hipstress.viewer")


def lifespan_hooks(app: Any) -> list[Callable[[], contextlib.AbstractAsyncContextManager[None]]]:
    """Async context managers that run the viewer service for the life of ``app``.

    The service is stored as ``app.state.viewer``; a failure to start it is logged and
    leaves the rest of the application running (the viewer then starts on first use).
    """

    @contextlib.asynccontextmanager
    async def viewer_service_hook() -> AsyncIterator[None]:
        service = ViewerService()
        app.state.viewer = service
        try:
            await run_in_threadpool(service.start)
        except Exception:  # noqa: BLE001 - the viewer must not take the app down
            _log.exception("viewer service did not start")
        try:
            yield
        finally:
            await run_in_threadpool(service.stop)

    return [viewer_service_hook]
