"""Segmentation of the needle map into regions and the choice of the target region (Ikeuchi et al. 1986,
sec. 2.4 steps 3-4)."""

from binpick.segment.regionmap import Regions, euler_number, rank_targets, segment, select_target
from binpick.segment.regions import Region

__all__ = ["Region", "Regions", "euler_number", "rank_targets", "segment", "select_target"]
