"""Outputs that cannot escape or destroy (issue 23, item 8): an atomic write replaces only a regular file
(never a device, a FIFO, a socket, a folder or a link); a file option refuses an existing file unless
``--overwrite``; a folder holding a symbolic link that leads outside it is refused as ``--out``; and
``verify_report`` sees a report whose files lie, or could lie, outside its folder."""

from __future__ import annotations

import json
import os
import socket
import stat
from pathlib import Path

import pytest

from vproto.cli import main
from vproto.errors import OutputError
from vproto.io import MANIFEST, ReportManifest, links_leaving, special_file, verify_report, write_text_atomic

pytestmark = pytest.mark.cli


def _run(argv, capsys) -> tuple[int, str, str]:
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def _specials(tmp_path: Path) -> dict[str, Path]:
    """A FIFO, a socket, a link to a regular file, a dangling link and a folder, made in ``tmp_path``."""
    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    sock = tmp_path / "sock"
    s = socket.socket(socket.AF_UNIX)
    s.bind(str(sock))
    s.close()
    (tmp_path / "real.csv").write_text("keep\n")
    (tmp_path / "link.csv").symlink_to(tmp_path / "real.csv")
    (tmp_path / "dangling.csv").symlink_to(tmp_path / "nowhere.csv")
    (tmp_path / "folder.csv").mkdir()
    return {"FIFO": fifo, "socket": sock, "symbolic link": tmp_path / "link.csv",
            "symbolic link to": tmp_path / "dangling.csv", "folder": tmp_path / "folder.csv"}


def test_special_file_names_what_is_there(tmp_path):
    found = {what: special_file(p) for what, p in _specials(tmp_path).items()}
    for what, text in found.items():
        assert text is not None and what in text, (what, text)
    assert special_file("/dev/null") == "a character device"  # looked at only
    assert special_file(tmp_path / "real.csv") is None and special_file(tmp_path / "missing") is None


def test_atomic_write_replaces_only_a_regular_file(tmp_path):
    for what, p in _specials(tmp_path).items():
        before = os.lstat(p)
        with pytest.raises(OutputError, match="only a regular file is replaced") as err:
            write_text_atomic(p, "x\n")
        assert str(p) in str(err.value)
        after = os.lstat(p)
        assert stat.S_IFMT(after.st_mode) == stat.S_IFMT(before.st_mode) and after.st_ino == before.st_ino, what
    assert (tmp_path / "real.csv").read_text() == "keep\n"  # the link's target untouched
    assert not (tmp_path / "nowhere.csv").exists()
    assert sorted(p.name for p in tmp_path.iterdir() if p.name.startswith(".")) == []  # no temporaries left
    write_text_atomic(tmp_path / "real.csv", "new\n")
    assert (tmp_path / "real.csv").read_text() == "new\n"


@pytest.mark.parametrize("option", ["--csv", "--out"])
def test_sweep_file_options_refuse_special_and_existing_files(tmp_path, capsys, option):
    specials = _specials(tmp_path)
    if option == "--out":  # the netCDF form: names ending in .nc (the [data] extra is checked first)
        pytest.importorskip("xarray")
        specials = {what: p.rename(p.with_name(p.name + ".nc")) for what, p in specials.items()}
    for what, p in specials.items():
        if what == "folder":
            continue
        code, out, err = _run(["sweep", "i4_crank", "--rpm", "1000:2000:500", option, p], capsys)
        assert code == 2 and out == "", (what, err)
        assert err.startswith(f"vproto: error: {option}: expected ") and str(p) in err, err
        assert "regular file" in err and what in err, err
    existing = tmp_path / ("old.nc" if option == "--out" else "old.csv")
    existing.write_text("mine\n")
    code, _, err = _run(["sweep", "i4_crank", "--rpm", "1000:2000:500", option, existing], capsys)
    assert code == 2 and "--overwrite" in err and "an existing file" in err, err
    assert existing.read_text() == "mine\n"
    code, _, err = _run(["sweep", "i4_crank", "--rpm", "1000:2000:500", option, existing, "--overwrite"], capsys)
    assert code == 0, err
    assert existing.read_text() != "mine\n" if option == "--csv" else existing.stat().st_size > 100


def test_simulate_rerun_refuses_a_fifo_and_an_existing_file(tmp_path, capsys):
    fifo = tmp_path / "run.rrd"
    os.mkfifo(fifo)
    code, _, err = _run(["simulate", "i4_crank", "--rpm", "3000", "--cycles", "2", "--rerun", fifo], capsys)
    assert code == 2 and "--rerun" in err and "FIFO" in err, err
    old = tmp_path / "old.rrd"
    old.write_bytes(b"x")
    code, _, err = _run(["simulate", "i4_crank", "--rpm", "3000", "--cycles", "2", "--rerun", old], capsys)
    assert code == 2 and "--overwrite" in err, err


def test_out_folder_with_a_link_leading_outside_is_refused(tmp_path, capsys):
    out, elsewhere = tmp_path / "out", tmp_path / "elsewhere"
    out.mkdir()
    elsewhere.mkdir()
    (out / "i4_crank").symlink_to(elsewhere)
    code, stdout, err = _run(["run", "--out", out, "--quiet"], capsys)
    assert code == 2 and stdout == "", err
    assert err.startswith("vproto: error: --out: expected a folder") and "i4_crank" in err and "outside" in err, err
    assert list(elsewhere.iterdir()) == [] and sorted(p.name for p in out.iterdir()) == ["i4_crank"]
    (out / "inside").symlink_to(out / "i4_crank", target_is_directory=True)  # inside, but through the leaving one
    assert sorted(p.name for p, _ in links_leaving(out)) == ["i4_crank", "inside"]
    (out / "i4_crank").unlink()
    (out / "inside").unlink()
    (out / "sub").mkdir()
    (out / "alias").symlink_to(out / "sub")  # a link that stays inside is fine
    assert links_leaving(out) == []


def _report(folder: Path) -> ReportManifest:
    folder.mkdir(parents=True, exist_ok=True)
    m = ReportManifest(folder, command="test", inputs={}).start()
    (folder / "model").mkdir(exist_ok=True)
    (folder / "model" / "a.json").write_text("{}\n")
    m.finish()
    return m


def test_verify_report_sees_links_and_listed_paths_outside(tmp_path):
    rep, elsewhere = tmp_path / "rep", tmp_path / "elsewhere"
    _report(rep)
    assert verify_report(rep) == []
    elsewhere.mkdir()
    (elsewhere / "a.json").write_text("{}\n")
    # the report's subfolder swapped for a link to a copy outside: same names, same bytes
    (rep / "model" / "a.json").unlink()
    (rep / "model").rmdir()
    (rep / "model").symlink_to(elsewhere)
    problems = verify_report(rep)
    assert any("symbolic link" in p and "outside the report folder" in p for p in problems), problems
    assert any("a.json" in p and "outside the report folder" in p for p in problems), problems
    # a manifest listing a path that climbs out
    (rep / "model").unlink()
    _report(rep)
    data = json.loads((rep / MANIFEST).read_text())
    data["files"]["../elsewhere/a.json"] = data["files"].pop("model/a.json")
    (rep / MANIFEST).write_text(json.dumps(data))
    problems = verify_report(rep)
    assert problems and all("outside the report folder" in p for p in problems), problems
