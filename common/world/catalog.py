"""The scene catalog: every scene of every source, its split, and a disk cache of rasterised scenes.

Three sources, each behind a loader that takes a directory path:

* ``r2v``: real floor plans (``WorldConfig.r2v_dir``, one ``.txt`` per plan), furnished by the
  placement model (toilets excluded: the plans' toilets are real);
* ``procthor``: ProcTHOR houses (``WorldConfig.procthor_dir``, ``house_*.json`` + ``assets.json``)
  with their own objects;
* ``generated``: ``WorldConfig.generated_scenes`` procedural houses ``gen_00000 …``, furnished.

Cache: a loaded scene is written to ``<cache_dir>/scenes/<source>/<name>-<key>.npz`` and a
rejected one to ``…-<key>.rejected.json`` (its reason and detail), where ``key`` hashes the
source file's bytes (or the generator seed), every setting that shapes a scene, and the source
code of the modules that build scenes (:data:`WORLD_CODE_VERSION`): editing a loader, the
placement model or a setting invalidates exactly the entries it affects. A cache file that
cannot be read is recomputed, never trusted.
"""

from __future__ import annotations

import hashlib
import json
import os
from collections import Counter
from collections.abc import Iterable, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from multiprocessing import get_context
from pathlib import Path

from tqdm import tqdm

from common.categories import object_index
from common.config import AgentConfig, WorldConfig
from common.config.world import FURNISH_SEED_STRIDE
from common.world.scene import Scene, SceneError, SceneRejected
from common.world.splits import check_split, split_of

SOURCES: tuple[str, ...] = ("r2v", "procthor", "generated")

_SCENE_MODULES = (
    "scene.py", "raster.py", "sources/r2v.py", "sources/r2v_parse.py", "sources/r2v_scale.py",
    "sources/procthor.py", "sources/placement.py", "sources/placement_geometry.py",
    "sources/placement_state.py", "sources/placement_poses.py", "sources/furniture.py",
    "sources/generator.py", "sources/generator_layout.py", "sources/generator_doors.py",
)


def _code_version() -> str:
    h = hashlib.sha256()
    here = Path(__file__).resolve().parent
    for name in _SCENE_MODULES + ("../categories.py",):
        p = here / name
        if p.exists():
            h.update(name.encode())
            h.update(p.read_bytes())
    return h.hexdigest()[:16]


#: Hash of the code that builds scenes; part of every cache key.
WORLD_CODE_VERSION = _code_version()


@dataclass(frozen=True)
class SceneRef:
    """One scene of the catalog: where it comes from and which split it is in."""

    source: str
    name: str
    split: str
    path: Path | None = None  # None for generated scenes
    seed: int | None = None  # generator seed for generated scenes


def _settings_json(world: WorldConfig, agent: AgentConfig) -> str:
    w = world.model_dump(mode="json", exclude={"r2v_dir", "procthor_dir", "cache_dir", "splits",
                                               "generated_scenes"})
    a = agent.model_dump(mode="json")
    return json.dumps({"world": w, "agent": a}, sort_keys=True)


def build_scene(ref: SceneRef, world: WorldConfig, agent: AgentConfig) -> Scene:
    """Build one scene from its source, uncached. Raises :class:`SceneRejected`."""
    from common.world.sources.placement import furnish

    if ref.source == "r2v":
        from common.world.sources.r2v import load_r2v

        assert ref.path is not None
        scene = load_r2v(ref.path, world)
        seed = world.furnish_seed * FURNISH_SEED_STRIDE + int(
            hashlib.sha256(ref.name.encode()).hexdigest()[:8], 16)
        return furnish(scene, seed, world.placement, agent,
                       exclude=frozenset({object_index("toilet")}))
    if ref.source == "procthor":
        from common.world.sources.procthor import load_procthor

        assert ref.path is not None
        return load_procthor(ref.path, world)
    if ref.source == "generated":
        from common.world.sources.generator import generate_house

        assert ref.seed is not None
        scene = generate_house(ref.seed, world)
        return furnish(scene, world.furnish_seed * FURNISH_SEED_STRIDE + ref.seed,
                       world.placement, agent)
    raise ValueError(f"unknown scene source {ref.source!r}; expected one of {list(SOURCES)}")


class SceneCatalog:
    """All scenes of the configured sources, with their splits and a disk cache.

    ``r2v_dir``/``procthor_dir`` override the config's folders (the ``--r2v-dir`` and
    ``--procthor-dir`` options of every command that reads scenes).
    """

    def __init__(
        self,
        world: WorldConfig | None = None,
        agent: AgentConfig | None = None,
        *,
        r2v_dir: Path | str | None = None,
        procthor_dir: Path | str | None = None,
        sources: Sequence[str] = SOURCES,
    ) -> None:
        self.world = world or WorldConfig()
        self.agent = agent or AgentConfig()
        self.r2v_dir = Path(r2v_dir) if r2v_dir else Path(self.world.r2v_dir)
        self.procthor_dir = Path(procthor_dir) if procthor_dir else Path(self.world.procthor_dir)
        for s in sources:
            if s not in SOURCES:
                raise ValueError(f"unknown scene source {s!r}; expected one of {list(SOURCES)}")
        self.sources = tuple(sources)
        self.cache_root = Path(self.world.cache_dir) / "scenes"
        self._settings = _settings_json(self.world, self.agent)
        self._refs: list[SceneRef] | None = None

    # ---- listing --------------------------------------------------------------------------

    def _list(self) -> list[SceneRef]:
        refs: list[SceneRef] = []
        splits = self.world.splits
        if "r2v" in self.sources and self.r2v_dir.is_dir():
            for p in sorted(self.r2v_dir.glob("*.txt")):
                if p.name.upper().startswith("LICENSE"):
                    continue
                refs.append(SceneRef("r2v", p.stem, split_of("r2v", p.stem, splits), p))
        if "procthor" in self.sources and self.procthor_dir.is_dir():
            for p in sorted(self.procthor_dir.glob("house_*.json"),
                            key=lambda q: (len(q.stem), q.stem)):
                refs.append(SceneRef("procthor", p.stem, split_of("procthor", p.stem, splits), p))
        if "generated" in self.sources:
            for seed in range(self.world.generated_scenes):
                name = f"gen_{seed:05d}"
                refs.append(SceneRef("generated", name, split_of("generated", name, splits),
                                     None, seed))
        return refs

    def refs(self, split: str = "all", sources: Iterable[str] | None = None) -> list[SceneRef]:
        """Scene references of a split (``train``/``val``/``test``/``all``), in a fixed order."""
        check_split(split)
        if self._refs is None:
            self._refs = self._list()
        wanted = set(sources) if sources is not None else set(self.sources)
        return [r for r in self._refs if r.source in wanted and (split == "all" or
                                                                  r.split == split)]

    def find(self, name: str) -> SceneRef:
        """The reference of a scene by name (``house_3``, ``gen_00012``, an R2V stem)."""
        for r in self.refs("all"):
            if r.name == name:
                return r
        raise KeyError(f"no scene named {name!r} in sources {list(self.sources)} "
                       f"(r2v_dir={self.r2v_dir}, procthor_dir={self.procthor_dir})")

    # ---- loading --------------------------------------------------------------------------

    def cache_key(self, ref: SceneRef) -> str:
        h = hashlib.sha256()
        h.update(WORLD_CODE_VERSION.encode())
        h.update(self._settings.encode())
        h.update(f"{ref.source}/{ref.name}/{ref.seed}".encode())
        if ref.path is not None:
            h.update(ref.path.read_bytes())
            if ref.source == "procthor":
                assets = ref.path.parent / "assets.json"
                if assets.exists():
                    h.update(assets.read_bytes())
        return h.hexdigest()[:20]

    def _paths(self, ref: SceneRef) -> tuple[Path, Path]:
        try:
            key = self.cache_key(ref)
        except OSError as e:
            raise SceneRejected("unreadable", f"{ref.path}: {e.strerror}") from e
        base = self.cache_root / ref.source / f"{ref.name}-{key}"
        return base.with_suffix(".npz"), Path(str(base) + ".rejected.json")

    def load(self, ref: SceneRef) -> Scene:
        """The scene, from the cache or built (and cached). Raises :class:`SceneRejected`."""
        npz, rej = self._paths(ref)
        if npz.exists():
            try:
                return Scene.load(npz)
            except SceneError:
                npz.unlink(missing_ok=True)  # corrupt cache entry: rebuild
        if rej.exists():
            try:
                d = json.loads(rej.read_text())
                raise SceneRejected(str(d["reason"]), str(d["detail"]))
            except (ValueError, KeyError, TypeError):
                rej.unlink(missing_ok=True)
        try:
            scene = build_scene(ref, self.world, self.agent)
        except SceneRejected as e:
            rej.parent.mkdir(parents=True, exist_ok=True)
            tmp = rej.with_name(rej.name + f".{os.getpid()}.tmp")
            tmp.write_text(json.dumps({"reason": e.reason, "detail": e.detail}))
            tmp.replace(rej)
            raise
        scene.save(npz)
        return scene

    def load_name(self, name: str) -> Scene:
        return self.load(self.find(name))

    def load_many(
        self, refs: Sequence[SceneRef], *, workers: int | None = None, progress: bool = True
    ) -> tuple[list[Scene], list[tuple[SceneRef, SceneRejected]]]:
        """Load (building and caching where needed) many scenes, in ``refs`` order.

        Scenes missing from the cache are built in ``workers`` spawned processes (default:
        the CPU count). Returns the loaded scenes and the rejections with their reasons.
        """
        todo = [r for r in refs if not self._paths(r)[0].exists()
                and not self._paths(r)[1].exists()]
        workers = workers if workers is not None else (os.cpu_count() or 1)
        if len(todo) > 1 and workers > 1:
            ctx = get_context("spawn")
            with ProcessPoolExecutor(max_workers=workers, mp_context=ctx) as pool:
                futures = [pool.submit(_build_and_cache, self._init_args(), r) for r in todo]
                for f in tqdm(futures, desc="building scenes", disable=not progress,
                              unit="scene"):
                    f.result()
        scenes: list[Scene] = []
        rejected: list[tuple[SceneRef, SceneRejected]] = []
        for r in tqdm(refs, desc="loading scenes", disable=not progress or len(todo) > 1,
                      unit="scene"):
            try:
                scenes.append(self.load(r))
            except SceneRejected as e:
                rejected.append((r, e))
        return scenes, rejected

    def _init_args(self) -> dict:
        return {
            "world": self.world.model_dump(mode="json"),
            "agent": self.agent.model_dump(mode="json"),
            "r2v_dir": str(self.r2v_dir),
            "procthor_dir": str(self.procthor_dir),
            "sources": list(self.sources),
        }

    def stats(self, split: str = "all", *, workers: int | None = None,
              progress: bool = True) -> dict[str, dict]:
        """Per source: scenes loaded, rejected, and rejection counts by reason."""
        out: dict[str, dict] = {}
        refs = self.refs(split)
        scenes, rejected = self.load_many(refs, workers=workers, progress=progress)
        loaded = Counter(s.source for s in scenes)
        for src in self.sources:
            reasons = Counter(e.reason for r, e in rejected if r.source == src)
            out[src] = {
                "listed": sum(1 for r in refs if r.source == src),
                "loaded": loaded.get(src, 0),
                "rejected": sum(reasons.values()),
                "reasons": dict(sorted(reasons.items())),
            }
        return out


def _build_and_cache(init: dict, ref: SceneRef) -> None:
    cat = SceneCatalog(
        WorldConfig.model_validate(init["world"]),
        AgentConfig.model_validate(init["agent"]),
        r2v_dir=init["r2v_dir"],
        procthor_dir=init["procthor_dir"],
        sources=init["sources"],
    )
    try:
        cat.load(ref)
    except SceneRejected:
        pass
