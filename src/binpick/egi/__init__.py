"""Orientation histograms (EGIs), viewer-dependent prototype tables and attitude by EGI matching
(Ikeuchi et al. 1986, sec. 2.3 and sec. 2.4 steps 5-6)."""

from binpick.egi.attitude import Attitude
from binpick.egi.face_settle import FaceSettle, settle_on_face
from binpick.egi.gaussian_image import EGI, histogram
from binpick.egi.matching import Classification, classify, match, match_brute_force, polish
from binpick.egi.recognition import Recognition, recognize
from binpick.egi.surface_fit import SurfaceFit, fit_surface, hypotheses
from binpick.egi.table import PrototypeTable, prototypes

__all__ = [
    "EGI",
    "Attitude",
    "Classification",
    "FaceSettle",
    "PrototypeTable",
    "Recognition",
    "SurfaceFit",
    "classify",
    "fit_surface",
    "histogram",
    "hypotheses",
    "match",
    "match_brute_force",
    "polish",
    "prototypes",
    "recognize",
    "settle_on_face",
]
