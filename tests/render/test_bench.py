"""`stereohead bench render`: one measured row per configuration, as a table and as JSON."""

import importlib.util
import json

import pytest

from stereohead.cli import main
from stereohead.render.bench import BenchCase, default_cases, parse_cases

KEYS = {"backend", "pairs_per_s", "render_share", "peak_rss_mib", "bytes_per_pair", "projected_50k_h"}


def test_cases_cover_the_splits_of_the_cores():
    assert default_cases(4, ray=True) == [BenchCase("local", 1, 4), BenchCase("local", 2, 2),
                                          BenchCase("local", 4, 1), BenchCase("ray", 4, 1)]
    assert parse_cases("1x2, 2x1,ray1,ray2", cores=2) == [BenchCase("local", 1, 2), BenchCase("local", 2, 1),
                                                           BenchCase("ray", 2, 1), BenchCase("ray", 1, 2)]
    for bad, message in (("2by1", "bad configuration '2by1': expected WORKERSxTHREADS"),
                         ("0x2", "bad configuration '0x2': workers and threads must be >= 1"),
                         ("rayx", "bad configuration 'rayx': expected WORKERSxTHREADS"),
                         ("", "no configuration to measure")):
        with pytest.raises(ValueError, match=message):
            parse_cases(bad)


@pytest.mark.mitsuba
def test_bench_render_measures_each_configuration(tmp_path, capsys, mi):
    out = tmp_path / "bench.json"
    code = main(["bench", "render", "--n", "4", "--resolution", "64x48", "--spp", "4", "--head-detail", "test",
                 "--shard-size", "2", "--identities", "0:2", "--cases", "1x2,2x1", "--frames", "full",
                 "--json", str(out), "--out", str(tmp_path / "scratch")])
    assert code == 0
    rows = json.loads(out.read_text())
    assert [r["name"] for r in rows] == ["local-1x2", "local-2x1"]
    for r in rows:
        assert KEYS <= set(r) and r["backend"] == "local" and r["pairs"] == 4
        assert r["pairs_per_s"] > 0 and 0 < r["render_share"] <= 1
        assert r["projected_50k_h"] == pytest.approx(50000 / r["pairs_per_s_rendering"] / 3600, rel=0.01)
        assert r["peak_rss_mib"] > 50, "the worker processes' memory is counted"
    assert rows[1]["peak_rss_mib"] > rows[0]["peak_rss_mib"], "two worker processes hold two sets of scenes"
    # same data whatever the split: the same bytes per pair, and the same shard files
    assert rows[0]["bytes_per_pair"] == rows[1]["bytes_per_pair"] > 1000
    a = json.loads((tmp_path / "scratch" / "local-1x2" / "manifest.json").read_text())["shards"]
    b = json.loads((tmp_path / "scratch" / "local-2x1" / "manifest.json").read_text())["shards"]
    assert {k: v["sha256"] for k, v in a.items()} == {k: v["sha256"] for k, v in b.items()}
    assert rows[0]["data_sha256"] == rows[1]["data_sha256"]
    table = capsys.readouterr().out
    assert "local-1x2" in table and "pairs/s" in table and "50k pairs h" in table
    assert main(["bench", "render", "--n", "4", "--cases", "1x2", "--out", str(tmp_path / "scratch")]) == 2
    assert main(["bench", "render", "--n", "4", "--cases", "1x2", "--repeat", "0", "--out", str(tmp_path / "s2")]) == 2


def test_bench_render_reports_head_windows_beside_full_frames(tmp_path, mi):
    out = tmp_path / "bench.json"
    assert main(["bench", "render", "--n", "2", "--resolution", "160x120", "--spp", "2", "--head-detail", "test",
                 "--shard-size", "2", "--identities", "0:2", "--cases", "1x2", "--json", str(out),
                 "--out", str(tmp_path / "scratch")]) == 0
    full, window = json.loads(out.read_text())
    assert (full["name"], window["name"]) == ("local-1x2", "local-1x2+head")
    assert window["pairs"] == full["pairs"] == 2
    assert window["bytes_per_pair"] < full["bytes_per_pair"], "a window stores fewer pixels"
    assert json.loads((tmp_path / "scratch" / "local-1x2+head" / "manifest.json").read_text())["window"]
    assert main(["bench", "render", "--n", "2", "--frames", "half", "--out", str(tmp_path / "s3")]) == 2


@pytest.mark.skipif(importlib.util.find_spec("ray") is not None, reason="Ray is installed")
def test_bench_ray_without_ray_is_a_clear_error(tmp_path, capsys):
    assert main(["bench", "render", "--n", "2", "--cases", "ray1", "--out", str(tmp_path / "s")]) == 2
    assert "pip install" in capsys.readouterr().err
