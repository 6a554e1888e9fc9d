"""Calibration of a real cell from a printed ChArUco board: each camera's intrinsics and distortion,
the stereo pair's extrinsics, each camera's pose in the world (the board on the bin floor), and where
the robot's base is (eye-to-hand, the board on the flange). Functions on arrays; the bundle's files are
read and written in :mod:`binpick.pipeline.cameras`."""

from binpick.calib.board import DICTIONARIES, ChArUcoBoard
from binpick.calib.detect import Detection, detect_board, mean_of_frames
from binpick.calib.handeye import HandEye, check_rotation_variety, solve_hand_eye
from binpick.calib.intrinsics import CameraCalibration, calibrate_intrinsics
from binpick.calib.stereo import StereoCalibration, calibrate_pair
from binpick.calib.world import board_pose, camera_world_pose, rig_world_pose

__all__ = [
    "DICTIONARIES",
    "CameraCalibration",
    "ChArUcoBoard",
    "Detection",
    "HandEye",
    "StereoCalibration",
    "board_pose",
    "calibrate_intrinsics",
    "calibrate_pair",
    "camera_world_pose",
    "check_rotation_variety",
    "detect_board",
    "mean_of_frames",
    "rig_world_pose",
    "solve_hand_eye",
]
