"""The accuracy report runs end to end on a tiny matrix and writes its three files."""
import csv

import pygame

from demo import accuracy


def test_pareto_front_keeps_only_unbeaten_points():
    pts = [(1.0, 5.0), (2.0, 1.0), (3.0, 2.0), (0.5, 9.0), (4.0, 0.5)]
    assert sorted(accuracy.pareto(pts)) == [0, 1, 3, 4]


def test_report_writes_csv_table_and_chart(tmp_path, monkeypatch):
    monkeypatch.setattr(accuracy, "SETTINGS", [
        ("wcsph", "-", 0.15, {}),
        ("dfsph", "-", 0.4, dict(tolerance=1.0)),
        ("pbf", "fast", None, None),
    ])
    accuracy.main(["--quick", "--out", str(tmp_path), "--particles", "150"])
    rows = list(csv.DictReader(open(tmp_path / "accuracy.csv")))
    assert len(rows) == 6
    for column in ("solver", "preset", "scene", "particles", "mean_density_error_pct",
                   "max_density_error_pct", "wall_s_per_sim_s", "ms_per_frame"):
        assert all(r[column] != "" for r in rows), column
    assert {r["solver"] for r in rows} == {"wcsph", "dfsph", "pbf"}
    assert [r["preset"] for r in rows if r["solver"] == "pbf"] == ["fast", "fast"]
    assert all(float(r["max_density_error_pct"]) >= float(r["mean_density_error_pct"]) for r in rows)
    table = (tmp_path / "accuracy.md").read_text()
    assert table.startswith("| scene | solver | preset") and table.count("\n") == 8
    image = pygame.image.load(str(tmp_path / "accuracy.png"))
    assert image.get_width() > 500
