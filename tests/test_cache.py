"""results/cache: a result is reused only while everything it was made from is unchanged."""

from sim import cache


def test_a_result_is_made_once_and_again_when_a_file_or_an_argument_changes(tmp_path, monkeypatch):
    monkeypatch.setattr(cache, "CACHE", tmp_path / "cache")
    src = tmp_path / "model.py"
    src.write_text("k = 1\n")
    made = []

    def make():
        made.append(1)
        return b"result %d" % len(made)

    assert cache.cached("x", "bin", [str(src)], [0.6], make) == b"result 1"
    assert cache.cached("x", "bin", [str(src)], [0.6], make) == b"result 1" and len(made) == 1
    assert cache.cached("x", "bin", [str(src)], [0.9], make) == b"result 2"
    src.write_text("k = 2\n")
    assert cache.cached("x", "bin", [str(src)], [0.6], make) == b"result 3"
    names = sorted(p.name for p in (tmp_path / "cache").iterdir())
    assert len(names) == 3 and all(n.startswith("x-") and n.endswith(".bin") for n in names)


def test_the_built_in_plant_is_keyed_by_its_model_and_every_parameter_file(tmp_path):
    files = cache.plant_files()
    assert {"sim/plant.py", "sim/params.py", "sim/plants/paper-0.6.toml", "sim/plants/paper-0.9.toml"} <= set(files)
    plug = tmp_path / "rig.py"
    plug.write_text("class Rig: pass\n")
    assert cache.plant_files(f"{plug}:Rig") == [str(plug.resolve())]
    assert cache.plant_files("my_pkg.rig:Rig") == []  # a module: nothing to read
