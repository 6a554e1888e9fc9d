"""PRISM binocular stereo (Nishihara 1984; Ikeuchi et al. 1986, sec. 2.2).

``match`` finds the disparity of a stereo pair from the signs of its ∇²G images, coarse guiding fine:
by default (``method='semiglobal'``) by census-like sign descriptors whose Hamming cost is aggregated
semi-globally inside each finer scale's band (``preset='fast'`` for a quicker, coarser search;
``match_fast`` is ``match(preset='fast')``), or with ``method='rounds'`` by binary correlation of patches
grown into slanted surfaces by rounds of warped matches; ``docs/stereo.md`` compares them.
``calibrate_heights`` measures the tables that turn disparity into height from a flat plate at known
heights; ``HeightTable.elevation`` makes the elevation map. ``keep_freed_memory`` asks glibc's malloc to
keep what it frees (a process that matches in a loop then does not fault its buffers in again).
"""

from binpick._allocator import keep_freed_memory
from binpick.prism.backdrop import bin_disparity
from binpick.prism.filters import laplacian_of_gaussian, pack_signs
from binpick.prism.heights import DEFAULT_PLATE_HEIGHTS, HeightTable, calibrate_heights, load_heights, search_range
from binpick.prism.maps import DisparityMap, ElevationMap, surface_normals
from binpick.prism.matching import match, match_fast
from binpick.prism.semiglobal import SemiGlobal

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
