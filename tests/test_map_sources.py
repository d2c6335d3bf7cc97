"""Map sources behind one interface (``gridbench.maps.sources``): one class per ``map.source``,
each with its schema, its hash part and its description; every shipped suite keeps the hash
its stored results carry."""

from __future__ import annotations

import hashlib
import json

import numpy as np
import pytest
from conftest import ROOT, SHARED_MOVINGAI, cli_env, run_cli, write_suite

from gridbench.maps import files, sources
from gridbench.maps.image import write_image, write_ros_map
from gridbench.maps.movingai import write_map
from gridbench.suite import load_suite, shipped_suites

SHARED_PLANNING = ROOT.parent / "shared" / "data" / "planning-datasets"

#: The hash of every shipped suite (with the shared maps where it needs files), recorded
#: before the map sources became classes: results stored under these hashes stay theirs.
SHIPPED_HASHES = {
    "images/floorplan": "50f7c201161ff30f",
    "maze_31x31": "32ce74d5c5316fee",
    "movingai/sample10-octile": "7622015e8287dfda",
    "movingai/sample10": "50487e64af3cefd2",
    "planning/mazes_032_moore": "7b59aeaf76ed9de2",
    "random_128x128": "c885367c58248edd",
    "random_32x32": "a8988a6794af988e",
    "random_5x5": "9668680b58727fc9",
    "random_8x8": "a26da7e3f2fa60a4",
    "rooms_32x32": "5c64288bd39258a1",
}
#: The hash of every shipped file suite with a stand-in for the digest of its files' bytes
#: (the MAPF maps of most are not here): the part of the hash its ``map:`` section gives.
SECTION_HASHES = {
    "images/floorplan": "07476c6c5e8e4c98",
    "movingai/city": "dbe6a9b812d2f0e0",
    "movingai/empty": "360a3d840069e85d",
    "movingai/game": "0ba70f4a747f1253",
    "movingai/maze": "11c3210c9c75ad48",
    "movingai/random": "899c28292d432646",
    "movingai/room": "ab48f7ffc16eea88",
    "movingai/sample10-octile": "5a5483457514d756",
    "movingai/sample10": "b81da542c6b8907b",
    "movingai/warehouse": "5bfa1ec689d49939",
    "planning/mazes_032_moore": "abadf4c15b422eb3",
}


def test_every_kind_is_one_class_behind_one_interface():
    assert sources.MAP_SOURCES == ("generator", "movingai", "images", "ros", "planning-dataset")
    for kind, cls in sources.SOURCES.items():
        assert cls.kind == kind and issubclass(cls, sources.MapSpec)
    assert not sources.GeneratorSource.from_files
    file_kinds = [k for k, c in sources.SOURCES.items() if issubclass(c, sources.MapSource)]
    assert file_kinds == ["movingai", "images", "ros", "planning-dataset"]
    assert all(sources.SOURCES[k].from_files for k in file_kinds)
    assert sources.MAP_SOURCE_OPTIONS["movingai"] == {"water": "blocked", "swamp": "free"}
    assert sources.MAP_SOURCE_OPTIONS["ros"] == {"unknown": "blocked", "downsample": 1}
    # gridbench.maps.files finds and digests files only; it knows no kind of source.
    assert not hasattr(files, "MapSource") and not hasattr(files, "MAP_SOURCES")


@pytest.mark.parametrize("name", sorted(shipped_suites()))
def test_shipped_suites_keep_their_hashes(name):
    suite = load_suite(name, maps_dirs=[SHARED_MOVINGAI, SHARED_PLANNING])
    assert isinstance(suite.map, sources.SOURCES[suite.source])
    assert (suite.maps is None) == (suite.source == "generator")
    if suite.map.from_files:
        assert suite.generator is None and suite.height is None and suite.params == {}
        stand_in = load_suite(name)
        # The digest of the files' bytes, given instead of read (a cached_property).
        stand_in.__dict__["_content_digest"] = "FAKE"
        assert stand_in.hash == SECTION_HASHES[name]
        assert stand_in.canonical()["source"] == suite.maps.canonical()
    if name in SHIPPED_HASHES:
        if suite.map.from_files and not (SHARED_MOVINGAI.is_dir() and SHARED_PLANNING.is_dir()):
            pytest.skip("the shared maps are not here")
        assert suite.hash == SHIPPED_HASHES[name]


def test_generator_source_owns_its_setting_and_hash_part():
    suite = load_suite(ROOT / "suites" / "random_8x8.yaml")
    spec = suite.map
    assert isinstance(spec, sources.GeneratorSource)
    assert (spec.generator, spec.height, spec.width) == ("random", 8, 8)
    assert suite.params == spec.params == {"density": [0.1, 0.3]}
    part = spec.hash_part(lambda: pytest.fail("a generator reads no file"))
    assert part == {"generator": "random", "height": 8, "width": 8, "params": spec.params}
    assert {k: suite.canonical()[k] for k in part} == part
    assert suite.describe_maps() == "random 8x8 {'density': [0.1, 0.3]}"
    assert suite.listing() == ("random", "8x8", "2000")
    drawn, report = spec.scenarios(lambda: [], 3, 0, 1, None, "4")
    assert report is None
    assert [s.id for s in drawn] == [s.id for s in suite.scenarios()[:3]]


def test_each_file_source_reads_its_own_files(tmp_path):
    """One suite per kind of file on the same grid: each class reads its format into it."""
    grid = np.zeros((6, 7), dtype=bool)
    grid[2, 1:6] = True
    write_map(tmp_path / "m.map", grid)
    write_image(tmp_path / "m.png", grid)
    write_ros_map(tmp_path / "r.yaml", grid)
    for kind, name, cls in (
        ("movingai", "m.map", sources.MovingAISource),
        ("images", "m.png", sources.ImageSource),
        ("ros", "r.yaml", sources.RosSource),
    ):
        path = write_suite(
            tmp_path / f"{kind}.yaml", f"count: 4\nmap: {{source: {kind}, files: [{name}]}}\n"
        )
        suite = load_suite(path)
        assert type(suite.map) is cls and suite.source == kind and suite.maps is suite.map
        (m,) = suite.map_files()
        assert m.grid.tolist() == grid.tolist()
        assert suite.listing() == (kind, "1 map", "4")
        assert suite.describe_maps().startswith(f"{kind} [{name}] (start/goal sampled")
        assert len(suite.scenarios()) == 4 and suite.scenario_report().maps == 1
        assert suite.canonical()["source"]["kind"] == kind
        assert suite.distribution()["generator"] is None
    # A folder entry picks up the files of its own kind only.
    (tmp_path / "maps").mkdir()
    for name in ("m.map", "m.png"):
        (tmp_path / "maps" / name).write_bytes((tmp_path / name).read_bytes())
    for kind, name in (("movingai", "m.map"), ("images", "m.png")):
        path = write_suite(
            tmp_path / "f.yaml", f"count: 2\nmap: {{source: {kind}, files: [maps]}}\n"
        )
        assert [m.path.name for m in load_suite(path).map_files()] == [name]


def test_listing_is_what_gridbench_suites_prints():
    proc = run_cli("suites", env=cli_env())
    assert proc.returncode == 0, proc.stderr
    rows = {line.split()[0]: line.split() for line in proc.stdout.splitlines()[1:]}
    for name, path in shipped_suites().items():
        kind, size, count = load_suite(path).listing()
        row = rows[name]
        assert row[2] == kind and " ".join(row[3:]).startswith(f"{size} {count} "), row


def test_planning_dataset_source_is_a_file_and_a_split():
    suite = load_suite("planning/mazes_032_moore")
    spec = suite.map
    assert isinstance(spec, sources.PlanningDatasetSource)
    assert (spec.file, spec.split) == ("mazes_032_moore_c8.trainval.npz", "valid")
    assert spec.canonical() == {
        "kind": "planning-dataset",
        "files": ["mazes_032_moore_c8.trainval.npz"],
        "scen": [],
        "per_map": None,
        "options": {"split": "valid"},
    }
    assert suite.listing() == ("planning-dataset", "1 map", "500")


def test_section_hashes_are_sha256_of_the_canonical_json():
    """The hash is the first 16 hex digits of sha256 over the sorted, compact canonical JSON
    (what the stored hashes above were made of)."""
    suite = load_suite("movingai/city")
    suite.__dict__["_content_digest"] = "FAKE"
    blob = json.dumps(suite.canonical(), sort_keys=True, separators=(",", ":"))
    assert hashlib.sha256(blob.encode()).hexdigest()[:16] == SECTION_HASHES["movingai/city"]
