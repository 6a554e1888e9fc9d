"""Photometric stereo (Ikeuchi et al. 1986, sec. 2.1): lookup-table calibration, needle maps."""

from binpick.photometric.needle import NeedleMap, Reason

__all__ = ["NeedleMap", "Reason"]
