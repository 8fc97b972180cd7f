"""The CLI dispatcher: one-line errors, coordinates with a leading minus sign."""

from tridentnet.cli import main
from tridentnet.cli_args import join_negative_coordinates


def test_negative_coordinates_are_read_as_values():
    argv = ["route", "--start", "-33.86,151.2,90", "--goal", "-33.87,151.21", "--osm", "-x.osm"]
    assert join_negative_coordinates(argv) == [
        "route",
        "--start=-33.86,151.2,90",
        "--goal=-33.87,151.21",
        "--osm",
        "-x.osm",
    ]


def test_southern_origin_world(tmp_path, capsys):
    assert main(["world", "synth", "--out", str(tmp_path / "w"), "--origin", "-33.86,151.2"]) == 0
    assert '"origin_lat_deg": -33.86' in (tmp_path / "w" / "manifest.json").read_text()


def test_os_errors_are_one_line(tmp_path, capsys):
    from tridentnet.globalplan.sample import tiny_town_osm_path

    rc = main(
        [
            "route",
            "--osm",
            str(tiny_town_osm_path()),
            "--start",
            "32.8801,-117.2335,90",
            "--goal",
            "32.8815,-117.2329",
            "--json",
            str(tmp_path),
        ]
    )
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "is a folder" in err[0] and "Traceback" not in err[0]
