"""The scene catalog: listing and splits per source, the disk cache and its invalidation."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from common.config import AgentConfig, WorldConfig
from common.world import catalog as catalog_module
from common.world.catalog import SceneCatalog
from common.world.scene import SceneRejected

DATA = (Path(__file__).resolve().parents[1] / ".." / "shared" / "data").resolve()


@pytest.fixture
def procthor_dir() -> Path:
    d = DATA / "procthor"
    if not d.is_dir():
        pytest.skip(f"ProcTHOR data not found at {d}")
    return d


def _catalog(tmp_path: Path, **kw) -> SceneCatalog:
    world = WorldConfig(cache_dir=tmp_path / "cache", generated_scenes=kw.pop("generated", 0))
    return SceneCatalog(world, AgentConfig(), **kw)


def test_listing_and_splits(tmp_path, procthor_dir):
    cat = _catalog(tmp_path, sources=("procthor",))
    refs = cat.refs("all")
    assert len(refs) == 14 and all(r.source == "procthor" for r in refs)
    assert [r.name for r in refs][:3] == ["house_0", "house_1", "house_2"]  # numeric order
    by_split = {s: {r.name for r in cat.refs(s)} for s in ("train", "val", "test")}
    assert by_split["val"] == {"house_9", "house_14"}
    assert by_split["test"] == {"house_1", "house_4", "house_18"}
    assert sum(len(v) for v in by_split.values()) == 14
    with pytest.raises(ValueError, match="split"):
        cat.refs("dev")
    with pytest.raises(KeyError, match="no scene named"):
        cat.find("house_99")


def test_cache_hit_skips_building(tmp_path, procthor_dir, monkeypatch):
    cat = _catalog(tmp_path, sources=("procthor",))
    ref = cat.find("house_0")
    first = cat.load(ref)
    calls = []
    monkeypatch.setattr(catalog_module, "build_scene", lambda *a: calls.append(a))
    second = cat.load(ref)
    assert calls == [] and second.content_hash() == first.content_hash()


def test_corrupt_cache_file_is_rebuilt_not_trusted(tmp_path, procthor_dir):
    cat = _catalog(tmp_path, sources=("procthor",))
    ref = cat.find("house_2")
    scene = cat.load(ref)
    npz, _ = cat._paths(ref)
    npz.write_bytes(b"not a zip file")
    again = cat.load(ref)
    assert again.content_hash() == scene.content_hash()
    assert npz.stat().st_size > 1000


def test_key_changes_with_source_bytes_and_settings(tmp_path, procthor_dir):
    src = tmp_path / "houses"
    src.mkdir()
    for name in ("house_0.json", "assets.json"):
        (src / name).write_bytes((procthor_dir / name).read_bytes())
    cat = _catalog(tmp_path, procthor_dir=src, sources=("procthor",))
    ref = cat.find("house_0")
    k1 = cat.cache_key(ref)
    other = SceneCatalog(WorldConfig(cache_dir=tmp_path / "cache", wall_thickness=0.2),
                         AgentConfig(), procthor_dir=src, sources=("procthor",))
    assert other.cache_key(other.find("house_0")) != k1
    (src / "house_0.json").write_text((src / "house_0.json").read_text().replace("2.055", "2.06"))
    assert cat.cache_key(ref) != k1


def test_rejections_are_cached_with_their_reason(tmp_path, procthor_dir):
    src = tmp_path / "houses"
    src.mkdir()
    (src / "assets.json").write_bytes((procthor_dir / "assets.json").read_bytes())
    (src / "house_0.json").write_text('{"rooms": []}')
    (src / "house_1.json").write_bytes((procthor_dir / "house_1.json").read_bytes())
    cat = _catalog(tmp_path, procthor_dir=src, sources=("procthor",))
    with pytest.raises(SceneRejected) as e:
        cat.load(cat.find("house_0"))
    reason = e.value.reason
    _, rej = cat._paths(cat.find("house_0"))
    assert rej.exists()
    stats = cat.stats("all", workers=1, progress=False)
    assert stats["procthor"] == {"listed": 2, "loaded": 1, "rejected": 1,
                                 "reasons": {reason: 1}}


def test_load_many_in_worker_processes_matches_serial(tmp_path, procthor_dir):
    cat = _catalog(tmp_path, sources=("procthor",))
    refs = cat.refs("val")
    scenes, rejected = cat.load_many(refs, workers=2, progress=False)
    assert rejected == [] and [s.name for s in scenes] == [r.name for r in refs]
    serial = _catalog(tmp_path / "b", sources=("procthor",))
    for s in scenes:
        t = serial.load(serial.find(s.name))
        assert np.array_equal(s.walls, t.walls) and s.content_hash() == t.content_hash()
