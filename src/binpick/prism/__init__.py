"""PRISM binocular stereo (Nishihara 1984; Ikeuchi et al. 1986, sec. 2.2)."""

from binpick.prism.maps import DisparityMap, ElevationMap

__all__ = ["DisparityMap", "ElevationMap"]
