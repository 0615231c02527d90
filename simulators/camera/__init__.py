"""The synthetic camera of the cell: frames of the base plate, an object with projected dots and
calibration boards, rendered through a Brown lens, with the truth of what they show."""

from simulators.camera.poses import convergent_poses, default_camera
from simulators.camera.scenes import SCENES, make_scene
from simulators.camera.simulator import SimSettings, simulate

__all__ = ["SCENES", "SimSettings", "convergent_poses", "default_camera", "make_scene", "simulate"]
