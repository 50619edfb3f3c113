"""The World's camera images: rendered by the true cameras at the physical pan/tilt, through the true lens, lit
by the scene's light and with the robot's image noise."""

import cv2
import numpy as np
import pybullet as pb

from eyehand_description import config
from .camera_model import EYES
from .renderer import egl_thread_error
from .true_robot import normal_noise


class Cameras:
    """The World's cameras (a part of :class:`eyehand_sim.world.World`)."""

    def _head_at(self, size):
        """The true head at ``size``."""
        if size is None:
            return self.true_head
        key = (int(size[0]), int(size[1]))
        if key not in self._heads:
            self._heads[key] = self.true_head.with_size(*key)
        return self._heads[key]

    def _noise_generator(self, eye):
        """Image noise of the n-th render of ``eye`` at this physics step of this scene (reproducible)."""
        key, counts = self._render_counts
        if key != self._steps:
            counts = {}
            self._render_counts = (self._steps, counts)
        n = counts.get(eye, 0)
        counts[eye] = n + 1
        return self.robot.noise_generator('image', self.seed, self._steps, EYES.index(eye), n)

    def render(self, eye='left', size=None, segmentation=False):
        """RGB image (H, W, 3) uint8 of one camera (the true one) at the current physical pan/tilt;
        with ``segmentation`` also the (H, W) body-id image. A true robot's image is lit by the scene's
        light, scaled by its gain and has noise added."""
        head = self._head_at(size)
        pan, tilt = self.pan_tilt()
        egl = self.renderer == 'egl'
        if egl and egl_thread_error(self._scene_thread):
            raise RuntimeError(egl_thread_error(self._scene_thread))
        direction = None if self.lighting is None else self.lighting.direction
        if egl and direction is None:   # the process's EGL client keeps the light the last World gave it
            direction = config.TINY_RENDERER_LIGHT_DIRECTION
        light = {} if direction is None else {'lightDirection': list(direction)}
        w, h = head.width, head.height
        flags = 0 if segmentation else pb.ER_NO_SEGMENTATION_MASK
        offset = config.EGL_RENDERER_SAMPLE_OFFSET if egl else config.TINY_RENDERER_SAMPLE_OFFSET
        # The tiny renderer does not clip at the near plane: the head's own
        # geometry around the lenses would stall it, so it is hidden meanwhile.
        # EGL draws invisible shapes into the segmentation mask: there the head
        # goes out of sight instead.
        hidden = () if egl else self._head_visuals
        if egl:
            head_pose = self._pb(pb.getBasePositionAndOrientation, self.head_id)
            self._pb(pb.resetBasePositionAndOrientation, self.head_id, (0.0, 0.0, -1000.0), head_pose[1])
        for link, _ in hidden:
            self._pb(pb.changeVisualShape, self.head_id, link, rgbaColor=(0, 0, 0, 0))
        try:
            _, _, rgba, _, seg = self._pb(pb.getCameraImage, w, h, head.view_matrix(pan, tilt, eye),
                                          head.projection_matrix(sample_offset=offset, eye=eye),
                                          renderer=pb.ER_BULLET_HARDWARE_OPENGL if egl else pb.ER_TINY_RENDERER,
                                          shadow=0, flags=flags, **light)
        finally:
            if egl:
                self._pb(pb.resetBasePositionAndOrientation, self.head_id, *head_pose)
            for link, rgba_link in hidden:
                self._pb(pb.changeVisualShape, self.head_id, link, rgbaColor=rgba_link)
        rgb = np.asarray(rgba, dtype=np.uint8).reshape(h, w, 4)[:, :, :3].copy()
        seg = np.asarray(seg, dtype=np.int32).reshape(h, w) if segmentation else None
        lens = self._lens_maps(head, eye)
        if lens is not None:    # the true lens: the renderer's pinhole image, distorted
            rgb = cv2.remap(rgb, *lens, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
            if segmentation:
                seg = cv2.remap(seg.astype(np.float32), *lens, cv2.INTER_NEAREST,
                                borderMode=cv2.BORDER_REPLICATE).astype(np.int32)
        if not self.robot.is_ideal:
            rng = self._noise_generator(eye)
            value = rgb.astype(np.float32)
            if self.lighting is not None:
                value *= np.float32(self.lighting.gain)
            if self.robot.image_noise_sd > 0.0:
                value += normal_noise(rng, value.shape, self.robot.image_noise_sd)
            np.rint(value, out=value)
            rgb = np.clip(value, 0, 255, out=value).astype(np.uint8)
        if segmentation:
            return rgb, seg
        return rgb

    def _lens_maps(self, head, eye):
        """cv2.remap maps from the distorted image's pixels to the pinhole image's, or None (no distortion)."""
        key = (head.width, head.height, eye)
        if key not in self._lens:
            if not head._k1[eye]:
                self._lens[key] = None
            else:
                u, v = np.meshgrid(np.arange(head.width) + 0.5, np.arange(head.height) + 0.5)  # pixel centres
                src = head.undistorted(np.stack([u, v], axis=-1), eye) - 0.5
                self._lens[key] = (src[..., 0].astype(np.float32), src[..., 1].astype(np.float32))
        return self._lens[key]

    def render_stereo(self, size=None):
        """(left, right) RGB images."""
        return self.render('left', size), self.render('right', size)
