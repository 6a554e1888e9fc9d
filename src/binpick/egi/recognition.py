"""Which catalogue part a region shows: its EGI, visible area and Euler number, and the stereo surface
(the 1983 system's recognition step before attitude, Ikeuchi et al. 1986, sec. 2.3)."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from binpick.egi.attitude import Attitude
from binpick.egi.gaussian_image import EGI
from binpick.egi.matching import match
from binpick.egi.surface_fit import SurfaceFit, fit_surface, hypotheses
from binpick.egi.table import PrototypeTable
from binpick.errors import InputError
from binpick.geometry.camera import Camera
from binpick.objects.model import PartModel

__all__ = ["Recognition", "recognize"]


@dataclass(frozen=True)
class Recognition:
    """The part a region shows, with its attitude.

    Attributes
    ----------
    name : str
        The catalogue entry's name; empty when nothing was recognised.
    attitude : Attitude
        The EGI's attitude of that part.
    fit : SurfaceFit or None
        The stereo surface's fit of that part (None without points).
    scores : dict
        Per entry: ``egi`` (match score), ``area_ok`` (the region is not larger than the part can show),
        ``euler_ok`` and ``cost`` (the surface fit's, mm², inf without points).
    reason : str
        Empty, or why nothing was recognised (then the object is falsy).
    """

    name: str
    attitude: Attitude
    fit: SurfaceFit | None = None
    scores: dict = field(default_factory=dict)
    reason: str = ""

    def __bool__(self) -> bool:
        return not self.reason


def recognize(
    egi: EGI,
    catalogue: Mapping[str, tuple[PartModel, PrototypeTable]],
    *,
    area_mm2: float | None = None,
    euler_number: int | None = None,
    points: NDArray[np.float64] | None = None,
    camera: Camera | None = None,
    depth: NDArray[np.float64] | None = None,
    area_margin: float = 1.2,
    n_refine: int = 4,
    retry_cost: float = 1.4,
    seen: NDArray[np.float64] | None = None,
    apart: NDArray[np.bool_] | None = None,
) -> Recognition:
    """The catalogue part that explains a region best.

    1. An entry is ruled out when the region's visible area (mm²) exceeds ``area_margin`` times the most
       any view of the part shows, or when the part's silhouette has a fixed Euler number
       (:attr:`PartModel.euler_number`) and the region's differs; if every entry is ruled out, all stay.
    2. Each remaining entry's attitude is matched by EGI (:func:`match`).
    3. With stereo ``points``, each entry's hypotheses are fitted to them (:func:`fit_surface`) and the
       lowest cost wins: the surface tells a nut from a bushing where their visible EGIs agree. Fits
       that are poor (``retry_cost``) but within twice the best are searched wider first. Without
       points, the highest EGI score wins.

    Parameters
    ----------
    egi : EGI
    catalogue : mapping of name to (PartModel, PrototypeTable)
    area_mm2 : float, optional
        The region's surface area in mm² (its EGI's ``total_area`` times a pixel's footprint at its depth).
    euler_number : int, optional
        The region's Euler number.
    points, camera, depth, seen, apart
        As in :func:`fit_surface`.
    area_margin : float
    n_refine : int
        As in :func:`match`.
    retry_cost : float
        As in :func:`fit_surface`: for the one entry of a catalogue of one, else for the entries within
        twice the best cost.

    Returns
    -------
    Recognition
    """
    if not catalogue:
        msg = "recognize needs a catalogue: a mapping of name to (PartModel, PrototypeTable)"
        raise InputError(msg)
    failed = Attitude(np.full((3, 3), np.nan), 0.0, (), egi.reason)
    if not egi:
        return Recognition("", failed, None, {}, egi.reason)
    gates = {}
    for name, (model, table) in catalogue.items():
        area_ok = area_mm2 is None or area_mm2 <= area_margin * float(np.max(table.total_areas))
        euler_ok = euler_number is None or model.euler_number is None or model.euler_number == euler_number
        gates[name] = (area_ok, euler_ok)
    names = [n for n, (a, e) in gates.items() if a and e] or list(catalogue)
    scores: dict = {}
    tried: dict = {}
    best = None
    for name in names:
        model, table = catalogue[name]
        att = match(egi, table, n_refine=n_refine)
        fit = None
        hyps = None
        cost = np.inf
        if points is not None and att:
            hyps = hypotheses([att.rotation] + [c[0] for c in att.candidates], model, egi.viewer)
            # with several entries, every one without the wide retry; those near the best then with it
            fit = fit_surface(model, hyps, points, camera=camera, depth=depth,
                              retry_cost=retry_cost if len(names) == 1 else None, seen=seen, apart=apart)
            cost = fit.cost if fit else np.inf
        scores[name] = {"egi": float(att.score), "area_ok": gates[name][0], "euler_ok": gates[name][1],
                        "cost": float(cost)}
        tried[name] = (att, fit, hyps)
        key = (cost, -att.score) if points is not None else (0.0, -att.score)
        if best is None or key < best[0]:
            best = (key, name, att, fit, hyps if points is not None and att else None)
    if points is not None:
        # the entries whose fit is poor but within twice the best are searched wider, then compared again
        low = min(v["cost"] for v in scores.values())
        for name, (att, fit, hyps) in tried.items():
            if len(names) == 1 or fit is None or not fit or not retry_cost < fit.cost <= 2 * low:
                continue
            # the hypotheses were searched: the wider search starts from their best fit alone
            again = fit_surface(catalogue[name][0], [fit.rotation], points, camera=camera, depth=depth,
                                retry_cost=retry_cost, seen=seen, apart=apart)
            if again and again.cost < fit.cost:
                tried[name] = (att, again, hyps)
                scores[name]["cost"] = float(again.cost)
        name = min(tried, key=lambda n: (scores[n]["cost"], -scores[n]["egi"]))
        return Recognition(name, tried[name][0], tried[name][1], scores)
    _, name, att, fit, _ = best
    return Recognition(name, att, fit, scores)
