"""A small client of ``normalgrasp serve``: standard library and NumPy only.

>>> client = normalgrasp.Client("http://127.0.0.1:8765")                     # doctest: +SKIP
>>> result = client.detect(points_camera, camera2world=camera2world)          # doctest: +SKIP
>>> result.grasps2world[0], result.widths[0], result.scores[0]                 # doctest: +SKIP

``detect`` returns the :class:`~normalgrasp.pipeline.GraspResult` that ``normalgrasp.detect``
returns on the same input (the document's numbers carry 9 decimals). A refused request raises
the error the library would raise (:class:`~normalgrasp.errors.InputError`,
:class:`~normalgrasp.errors.ConfigError`) with the service's one-line message; anything else the
service answers with is a :class:`ServiceError` holding the HTTP status.
"""

from __future__ import annotations

import base64
import io
import json
import urllib.error
import urllib.request
from pathlib import Path

import numpy as np

from .errors import ConfigError, InputError, NormalGraspError


class ServiceError(NormalGraspError):
    """The service refused or failed a request: ``status`` is the HTTP status (503: busy, retry)."""

    def __init__(self, status: int, message: str):
        super().__init__(f"{message} (HTTP {status})")
        self.status = status


class Client:
    """A client of the service at ``url``; ``token`` is its bearer token (``--token-file``), if any."""

    def __init__(self, url: str = "http://127.0.0.1:8765", token: "str | None" = None, timeout: float = 120.0):
        self.url = url.rstrip("/")
        self.token = token
        self.timeout = timeout

    def health(self) -> dict:
        return self._call("GET", "/v1/health")

    def info(self) -> dict:
        return self._call("GET", "/v1/info")

    def detect(self, points, normals=None, *, camera2world=None, viewpoint=None, intrinsics=None, units: str = "m",
               gripper: "str | None" = None, config: "dict | None" = None, top: "int | None" = None,
               seed: "int | None" = None):
        """Grasps on ``points``: an ``(n, 3)`` or ``(n, 6)`` float array (``normals (n, 3)``
        optional), or a path to a cloud file the service reads as the CLI does.

        camera2world : (4, 4) camera2world, for a cloud in the camera frame.
        viewpoint : (3,) the camera's position in the world frame, for a cloud given in it.
        config : tables as a ``--config`` TOML holds them (``{"ranking": {"top_k": 5}}``).
        """
        if isinstance(points, (str, Path)):
            path = Path(points)
            data, fmt, name = path.read_bytes(), path.suffix.lower().lstrip("."), path.name
        else:
            array = np.asarray(points)
            if normals is not None:
                array = np.concatenate([array, np.asarray(normals)], axis=1)
            buffer = io.BytesIO()
            np.save(buffer, array, allow_pickle=False)
            data, fmt, name = buffer.getvalue(), "npy", "<array>"
        body = {"cloud": base64.b64encode(data).decode("ascii"), "format": fmt, "units": units, "name": name}
        optional = {"camera2world": camera2world, "viewpoint": viewpoint, "intrinsics": intrinsics, "gripper": gripper,
                    "config": config, "top": top, "seed": seed}
        body.update({k: np.asarray(v, dtype=float).tolist() if k in ("camera2world", "viewpoint", "intrinsics") else v
                     for k, v in optional.items() if v is not None})
        from .pipeline import GraspResult

        return GraspResult.from_dict(self._call("POST", "/v1/detect", body))

    def _call(self, method: str, path: str, body=None) -> dict:
        headers = {"Accept": "application/json"}
        data = None
        if body is not None:
            data = json.dumps(body).encode()
            headers["Content-Type"] = "application/json"
        if self.token is not None:
            headers["Authorization"] = f"Bearer {self.token}"
        request = urllib.request.Request(self.url + path, data=data, headers=headers, method=method)
        try:
            with urllib.request.urlopen(request, timeout=self.timeout) as response:
                return json.loads(response.read())
        except urllib.error.HTTPError as exc:
            try:
                reply = json.loads(exc.read())
            except ValueError:
                reply = {}
            message = str(reply.get("error", exc.reason))
            kind = {"InputError": InputError, "ConfigError": ConfigError}.get(reply.get("kind"))
            if kind is not None:
                raise kind(message) from None
            raise ServiceError(exc.code, message) from None
        except (urllib.error.URLError, ConnectionError) as exc:
            reason = getattr(exc, "reason", exc)
            if isinstance(reason, ConnectionError) and data is not None:  # refused while the body was being sent
                raise ServiceError(0, f"{self.url} closed the connection during a {len(data)}-byte request (a body over "
                                      f"its --max-bytes is refused: /v1/info lists the limits)") from None
            raise ServiceError(0, f"cannot reach {self.url} ({reason})") from None

