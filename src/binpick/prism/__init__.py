"""PRISM binocular stereo (Nishihara 1984; Ikeuchi et al. 1986, sec. 2.2).

``match`` finds the disparity of a stereo pair from the signs of its ∇²G images, coarse guiding fine:
by default (``method='semiglobal'``) by census-like sign descriptors whose Hamming cost is aggregated along
eight paths inside each finer scale's band, ``method='rounds'`` by binary correlation of patches grown
into slanted surfaces by rounds of warped matches (``docs/stereo.md`` compares them); ``match_fast`` is the
paper's core in a few passes of one kernel per scale. ``calibrate_heights`` measures the tables that turn
disparity into height from a flat plate at known heights; ``HeightTable.elevation`` makes the elevation
map. ``keep_freed_memory`` asks glibc's malloc to keep what it frees, which the fast matcher's speed
depends on.
"""

from binpick._allocator import keep_freed_memory
from binpick.prism.backdrop import bin_disparity
from binpick.prism.fast import match_fast
from binpick.prism.filters import laplacian_of_gaussian, pack_signs
from binpick.prism.heights import DEFAULT_PLATE_HEIGHTS, HeightTable, calibrate_heights, load_heights, search_range
from binpick.prism.maps import DisparityMap, ElevationMap
from binpick.prism.matching import SemiGlobal, match
from binpick.prism.normals import surface_normals

__all__ = [
    "DEFAULT_PLATE_HEIGHTS",
    "DisparityMap",
    "ElevationMap",
    "HeightTable",
    "SemiGlobal",
    "bin_disparity",
    "calibrate_heights",
    "keep_freed_memory",
    "laplacian_of_gaussian",
    "load_heights",
    "match",
    "match_fast",
    "pack_signs",
    "search_range",
    "surface_normals",
]
