"""The rendered scenes the benchmarks' ``sim/...`` cases run on, built once and cached.

Full mode: three 640 × 480 piles of ten tori in matte plastic, two in glossy plastic, and two single
tori in the empty bin (spp 64, sensor noise on). ``quick``: one matte and one glossy pile of ten tori
at 320 × 240, spp 8. Each scene is rendered by :func:`binpick.sim.make_scene` on first use and saved
as a bundle in ``binpick._cache.cache_dir('bench-scenes')``, under a key made of every parameter that
fixes it (the full :class:`~binpick.sim.RigSettings` included), so a later run loads it in seconds.
"""

from __future__ import annotations

import hashlib
import json
import sys
import time
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field

from binpick._cache import SCENE_VERSION, cache_dir
from binpick.io.scene import Scene

__all__ = ["SceneSpec", "bench_specs", "load", "scenes"]

@dataclass(frozen=True)
class SceneSpec:
    """Everything that fixes one benchmark scene.

    Attributes
    ----------
    kind : {'pile', 'single'}
        A pile of ``n_objects`` parts, or one part alone in the bin.
    material : {'matte', 'glossy'}
    seed : int
        Seeds the pile and the rendering (:func:`binpick.sim.make_scene`).
    n_objects : int
    model : str
        The part (``'torus'``, the paper's doughnut).
    width, height, spp : int
        Image size and path-tracing samples per pixel.
    noise : bool
        Sensor noise on.
    rig : dict
        Further :class:`~binpick.sim.RigSettings` overrides.
    """

    kind: str
    material: str
    seed: int
    n_objects: int = 10
    model: str = "torus"
    width: int = 640
    height: int = 480
    spp: int = 64
    noise: bool = True
    rig: dict = field(default_factory=dict)

    @property
    def name(self) -> str:
        """A short label, e.g. ``'pile/matte/seed0'``."""
        return f"{self.kind}/{self.material}/seed{self.seed}"

    @property
    def size(self) -> str:
        """``'<width>x<height>'``."""
        return f"{self.width}x{self.height}"

    def rig_kwargs(self) -> dict:
        """The :func:`~binpick.sim.make_scene` overrides of :class:`~binpick.sim.RigSettings`."""
        return {"width": self.width, "height": self.height, "spp": self.spp, "material": self.material,
                "noise": self.noise, **self.rig}

    def key(self) -> str:
        """The cache key: readable parameters, then a hash of the complete rig settings."""
        from binpick.sim import RigSettings

        settings = RigSettings.from_dict({**RigSettings().to_dict(), **self.rig_kwargs()}).to_dict()
        doc = json.dumps({"v": SCENE_VERSION, "n": self.n_objects, "model": self.model, "seed": self.seed,
                          "rig": settings}, sort_keys=True, default=str)
        digest = hashlib.sha256(doc.encode()).hexdigest()[:12]
        return (f"v{SCENE_VERSION}-{self.kind}-{self.model}-n{self.n_objects}-seed{self.seed}-{self.size}"
                f"-spp{self.spp}-{self.material}{'' if self.noise else '-clean'}-{digest}")


def bench_specs(*, quick: bool = False) -> list[SceneSpec]:
    """The benchmark scenes: see the module docstring."""
    if quick:
        small = {"width": 320, "height": 240, "spp": 8}
        return [SceneSpec("pile", "matte", 0, **small), SceneSpec("pile", "glossy", 1, **small)]
    piles = [SceneSpec("pile", "matte", s) for s in (0, 1, 2)] + [SceneSpec("pile", "glossy", s) for s in (3, 4)]
    singles = [SceneSpec("single", "matte", s, n_objects=1) for s in (0, 1)]
    return piles + singles


def load(spec: SceneSpec, *, cache: bool = True) -> Scene:
    """The scene of ``spec``: from the cache when there, else rendered now (and cached).

    Parameters
    ----------
    spec : SceneSpec
    cache : bool
        Read and write ``cache_dir('bench-scenes')``; False renders without touching the disk.

    Returns
    -------
    Scene
    """
    from binpick.io import load_bundle, save_bundle
    from binpick.sim import make_scene

    path = cache_dir("bench-scenes") / spec.key() if cache else None
    if path is not None and (path / "scene.json").is_file():
        return load_bundle(path)
    print(f"note: rendering bench scene {spec.name} at {spec.size}, spp {spec.spp} (cached afterwards)",
          file=sys.stderr, flush=True)
    t0 = time.perf_counter()
    scene = make_scene(spec.seed, spec.n_objects, spec.model, **spec.rig_kwargs())
    print(f"note: rendered {spec.name} in {time.perf_counter() - t0:.0f} s", file=sys.stderr, flush=True)
    if path is not None:
        save_bundle(scene, path, overwrite=True)
    return scene


def scenes(
    *,
    quick: bool = False,
    kind: str | None = None,
    material: str | None = None,
    specs: Iterable[SceneSpec] | None = None,
) -> Iterator[tuple[SceneSpec, Scene]]:
    """The benchmark scenes, one at a time (each loaded or rendered when reached).

    Parameters
    ----------
    quick : bool
        The quick set (:func:`bench_specs`).
    kind, material : str, optional
        Keep only the scenes of this kind (``'pile'``, ``'single'``) or material.
    specs : iterable of SceneSpec, optional
        These scenes instead of the benchmark's own (e.g. a tiny one in a test).

    Yields
    ------
    (SceneSpec, Scene)
    """
    for spec in bench_specs(quick=quick) if specs is None else specs:
        if (kind is None or spec.kind == kind) and (material is None or spec.material == material):
            yield spec, load(spec)

