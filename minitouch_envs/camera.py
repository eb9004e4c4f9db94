"""The camera of a :class:`~minitouch_envs.simulator.Simulator`: its matrices, the TinyRenderer frame, and the
backdrops that stand in for a table (flat colour or the reference's textured model) so that it is not rasterised.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from minitouch_envs.quiet import quiet_output

with quiet_output():  # PyBullet prints its build time when imported
    import pybullet as p
    from pybullet_utils.bullet_client import BulletClient

_GRAY_WEIGHTS = np.array([0.299, 0.587, 0.114], dtype=np.float32)


class Camera:
    """
    The camera methods of :class:`~minitouch_envs.simulator.Simulator`, which owns the client (``client``, ``gui``);
    the backdrop state is the camera's own.
    """

    client: BulletClient
    gui: bool

    def __init__(self) -> None:
        self._backdrop: np.ndarray | None = None
        #: With :meth:`use_textured_backdrop`: the backdrop's URDF, pose and camera, and its frames by size.
        self._textured: tuple[str, tuple[float, ...], tuple[float, ...], tuple[float, ...]] | None = None
        self._textured_frames: dict[tuple[int, int], np.ndarray] = {}

    def camera_matrices(
        self, target: Sequence[float], distance: float, yaw: float, pitch: float, fov: float, near: float, far: float
    ) -> tuple[tuple[float, ...], tuple[float, ...]]:
        """:return: view and projection matrices of a camera orbiting ``target`` (angles in degrees)."""
        bc = self.client
        view = bc.computeViewMatrixFromYawPitchRoll(list(target), distance, yaw, pitch, 0.0, 2)
        projection = bc.computeProjectionMatrixFOV(fov, 1.0, near, far)
        return view, projection

    def use_as_backdrop(self, body: int, view: Sequence[float], projection: Sequence[float]) -> None:
        """
        Draw a large flat body (the table) as the image background instead of rasterising it.

        TinyRenderer's cost grows with the pixels it shades: a table filling the view costs about 1 ms of an
        84 x 84 image, more than the whole robot. Without shadows a flat box renders in one uniform colour, so
        this reads that colour once, hides the body's visual shape and paints every pixel that nothing else
        covers with it: the images are the same, pixel for pixel, at a fraction of the cost. The body still
        collides as before. Skipped in the GUI, which should show the table.

        :param body: a body that alone fills the view of the camera given by ``view`` and ``projection``.
        """
        if self.gui:
            return
        colours = self.render(16, 16, view, projection).reshape(-1, 3)
        if np.any(colours != colours[0]):
            raise ValueError(f"body {body} does not render in one uniform colour; it cannot be a backdrop")
        self._backdrop = colours[0].copy()
        self._hide(body)

    def use_textured_backdrop(
        self,
        body: int,
        urdf: str,
        position: Sequence[float],
        view: Sequence[float],
        projection: Sequence[float],
    ) -> None:
        """
        Show a textured model (the reference's table) in place of a flat body, as the image background.

        The model is rendered alone, once per image size, in a scratch DIRECT client of its own (so it never
        enters this world's physics or its body ids), for the camera ``view`` / ``projection``; every pixel that
        nothing else covers shows that frame. ``body``'s visual shape is hidden; it still collides as before.
        Frames of another camera would not see the model: call this with the one camera :meth:`render` is given.
        Skipped in the GUI, which shows ``body`` as it is.

        :param body: the flat body the model stands for (it keeps its collision shape).
        :param urdf: the model's URDF (its visual shapes and textures are what is drawn).
        :param position: the model's base position.
        """
        if self.gui:
            return
        self._textured = (urdf, tuple(position), tuple(view), tuple(projection))
        self._textured_frames = {}
        self._backdrop = None
        self._hide(body)

    def _hide(self, body: int) -> None:
        """Make a body's visual shape transparent: the renderer skips it (its collision shape stays)."""
        rgba = self.client.getVisualShapeData(body)[0][7]
        self.client.changeVisualShape(body, -1, rgbaColor=[*rgba[:3], 0.0])

    def _textured_frame(self, width: int, height: int) -> np.ndarray:
        """:return: the textured backdrop's RGB frame at this size (rendered once, in a scratch client)."""
        key = (width, height)
        if key not in self._textured_frames:
            assert self._textured is not None
            urdf, position, view, projection = self._textured
            with quiet_output():
                scratch = BulletClient(connection_mode=p.DIRECT)
            try:
                scratch.loadURDF(urdf, basePosition=list(position), useFixedBase=True)
                self._textured_frames[key] = _camera_image(scratch, width, height, view, projection)[0].copy()
            finally:
                scratch.disconnect()
        return self._textured_frames[key]

    def render(
        self, width: int, height: int, view: Sequence[float], projection: Sequence[float], gray: bool = False
    ) -> np.ndarray:
        """
        Render the scene with the CPU TinyRenderer (deterministic, works without a display).

        :return: ``(height, width, 3)`` RGB or ``(height, width)`` grayscale ``uint8`` image.
        """
        rgb, depth = _camera_image(self.client, width, height, view, projection)
        if self._backdrop is not None or self._textured is not None:
            empty = depth >= 1.0  # pixels nothing was drawn on: the backdrop's
            rgb = rgb.copy()
            rgb[empty] = self._backdrop if self._backdrop is not None else self._textured_frame(width, height)[empty]
        if not gray:
            return rgb
        return np.clip(rgb.astype(np.float32) @ _GRAY_WEIGHTS + 0.5, 0, 255).astype(np.uint8)


def _camera_image(
    client: BulletClient, width: int, height: int, view: Sequence[float], projection: Sequence[float]
) -> tuple[np.ndarray, np.ndarray]:
    """:return: a TinyRenderer frame's ``(height, width, 3)`` RGB (a view of PyBullet's buffer) and its depth"""
    _, _, pixels, depth, _ = client.getCameraImage(
        width,
        height,
        viewMatrix=view,
        projectionMatrix=projection,
        renderer=p.ER_TINY_RENDERER,
        flags=p.ER_NO_SEGMENTATION_MASK,
        shadow=0,
    )
    rgb = np.asarray(pixels, dtype=np.uint8).reshape(height, width, 4)[:, :, :3]
    return rgb, np.asarray(depth).reshape(height, width)
