"""model/scan_io/text_lines.py: a text file's lines without a string per line (the lines
str.splitlines() gives), parsed a chunk at a time, written back a run at a time, and read again
for the writer only if the file has not changed; the PTX reader's sensor frame is the point lines'
own coordinates where the transform is rigid."""
import io

import numpy as np
import pytest

import model.scan_io.text_lines as text_lines
from model.clean import station_points
from model.errors import ScanInputError
from model.scan_io import one_read_for_writes, read_scan, write_scan
from model.scan_io.line_runs import BatchedWriter, true_runs
from model.scan_io.text_lines import TextLines, load_table, read_text_lines
from tests.test_formats_real import REAL

TEXTS = ["", "a", "a\n", "a\nb", "a\r\nb\r\n", "\n\n", "x\n\ny\n", "é 1\nü 2", "  1 2 3  \n4 5 6"]


@pytest.mark.parametrize("text", TEXTS)
def test_the_lines_are_those_of_splitlines(text):
    lines = TextLines.of_bytes(text.encode("utf-8"))
    expected = text.splitlines()
    assert list(lines) == expected and len(lines) == len(expected)
    if expected:
        assert lines[-1] == expected[-1] and list(lines[1:]) == expected[1:] and list(lines[1:][1:]) == expected[2:]
        assert lines[::2] == expected[::2]
        assert lines.text() == "".join(line + "\n" for line in expected)


def test_unusual_line_breaks_and_bad_bytes(tmp_path):
    for name, text in (("cr", "1 2 3\r4 5 6\r"), ("ff", "1 2 3\x0c4 5 6"), ("ls", "1 2 3\u20284 5 6")):
        (tmp_path / name).write_text(text, encoding="utf-8", newline="")
        lines = read_text_lines(tmp_path / name, "PTS")
        assert isinstance(lines, list) and lines == text.splitlines()
    (tmp_path / "bad").write_bytes(b"1 2 3\n\xff\xfe\n")
    with pytest.raises(ScanInputError, match="not a PTS file"):
        read_text_lines(tmp_path / "bad", "PTS")


def test_a_table_is_parsed_a_chunk_at_a_time(monkeypatch):
    monkeypatch.setattr(text_lines, "PARSE_CHUNK_LINES", 3)
    rows = [f"{k} {k + 0.5} {-k} {k % 7}" for k in range(10)]
    lines = TextLines.of_bytes("\n".join(rows).encode())
    assert np.array_equal(load_table(lines, None, 3), np.loadtxt(io.StringIO("\n".join(rows))))
    assert np.array_equal(load_table(rows, None, 3), np.loadtxt(io.StringIO("\n".join(rows))))
    wider = TextLines.of_bytes("\n".join(rows[:6] + ["1 2 3 4 5"] + rows[7:]).encode())
    assert load_table(wider, None, 3) is None        # another width in a later chunk
    commented = TextLines.of_bytes("\n".join(rows[:4] + ["# note"] + rows[5:]).encode())
    assert load_table(commented, None, 3) is None    # loadtxt would skip it: the rows would not line up


@pytest.mark.parametrize("chunk_bytes", [1, 10, 1 << 20])
def test_runs_of_lines_are_written_as_they_are(tmp_path, chunk_bytes):
    text = "h1\nh2\r\n1 2 3\r\n4 5 6\n\n7 8 9"
    lines = TextLines.of_bytes(text.encode())
    expected = text.splitlines()
    with open(tmp_path / "out", "wb") as handle:
        handle.write(b"first\n")
        lines.write(handle, 1, 6, chunk_bytes=chunk_bytes)
        handle.write(b"last\n")
    assert (tmp_path / "out").read_text() == "first\n" + "".join(s + "\n" for s in expected[1:6]) + "last\n"


@pytest.mark.parametrize("chunk_bytes", [1, 7, 60, 1 << 20])
@pytest.mark.parametrize("held", ["TextLines", "list"])
def test_batched_runs_pieces_and_long_runs_keep_their_order(tmp_path, chunk_bytes, held):
    """Short runs gathered, runs over chunk_bytes copied straight, text pieces between: the file
    is what writing each piece in turn gives, whatever the chunk."""
    rows = [f"{k} {k + 0.5} -{k}" for k in range(40)]
    text = "\r\n".join(rows[:20]) + "\n" + "\n".join(rows[20:])   # both breaks, no final one
    lines = TextLines.of_bytes(text.encode()) if held == "TextLines" else text.splitlines()
    keep = np.zeros(40, bool)
    keep[[0, 2, 3, 9]] = True
    keep[12:35] = True                     # one long run across the change of break
    with open(tmp_path / "out", "wb") as handle, BatchedWriter(handle, chunk_bytes) as out:
        out.text("head\n")
        out.lines(lines, 5, 7)
        out.kept_runs(lines, keep[10:], 10)
        out.text("0 0 0\n" * 2)
        out.kept_runs(lines, keep[:10])
        out.kept_runs(lines, keep[:12], removed_as=b"gap\n")     # each line not kept as those bytes
    expected = (["head"] + rows[5:7] + rows[12:35] + ["0 0 0"] * 2 + [rows[k] for k in (0, 2, 3, 9)]
                + [rows[k] if keep[k] else "gap" for k in range(12)])
    assert (tmp_path / "out").read_bytes() == ("\n".join(expected) + "\n").encode()


@pytest.mark.parametrize("seed", range(6))
def test_batched_runs_of_random_masks_are_the_lines_one_by_one(tmp_path, seed):
    rng = np.random.default_rng(seed)
    rows = [" ".join(str(v) for v in rng.integers(0, 10 ** int(rng.integers(1, 6)), 3)) for _ in range(300)]
    lines = TextLines.of_bytes(("\r\n" if seed % 2 else "\n").join(rows).encode())
    keep = rng.random(300) < rng.choice([0.1, 0.5, 0.97])
    keep[int(rng.integers(0, 200)):][:int(rng.integers(0, 100))] = bool(seed % 3)   # a long run either way
    removed_as = b"0 0 0\n" if seed % 3 else None
    with open(tmp_path / "out", "wb") as handle, BatchedWriter(handle, int(rng.choice([1, 16, 200, 5000]))) as out:
        out.kept_runs(lines, keep[40:], 40, removed_as)
    expected = [row if kept else "0 0 0" for row, kept in zip(rows[40:], keep[40:]) if kept or removed_as]
    assert (tmp_path / "out").read_bytes() == "".join(row + "\n" for row in expected).encode()


def test_true_runs():
    assert true_runs(np.array([1, 1, 0, 1, 0, 0, 1], bool)) == [(0, 2), (3, 4), (6, 7)]
    assert true_runs(np.zeros(3, bool)) == [] and true_runs(np.ones(2, bool)) == [(0, 2)]


@pytest.mark.parametrize("name", ["pdal_no-color.ptx", "pdal_test.pts"])
def test_the_writer_refuses_a_file_changed_since_it_was_read(tmp_path, name):
    path = tmp_path / name
    path.write_bytes((REAL / name).read_bytes())
    scan = read_scan(path)
    write_scan(scan, np.ones(len(scan), bool), tmp_path / f"out_{name}")
    assert (tmp_path / f"out_{name}").read_text().splitlines()[:3] == path.read_text().splitlines()[:3]
    with open(path, "a") as handle:
        handle.write("\n")
    with pytest.raises(ScanInputError, match="changed since it was read"):
        write_scan(scan, np.ones(len(scan), bool), tmp_path / f"again_{name}")
    path.unlink()
    with pytest.raises(ScanInputError, match="gone since it was read"):
        write_scan(scan, np.ones(len(scan), bool), tmp_path / f"again_{name}")


def _xyz_text() -> bytes:
    rng = np.random.default_rng(3)
    rows = "".join(f"{x:.4f} {y:.4f} {z:.4f} {i}\n" for (x, y, z), i in zip(rng.normal(size=(500, 3)) * 5,
                                                                          rng.integers(0, 255, 500)))
    return ("# x y z intensity\n" + rows).encode()


@pytest.mark.parametrize("name", ["pdal_no-color.ptx", "pdal_test.pts", "scan.xyz"])
def test_the_cleaned_scan_and_its_virtual_points_read_the_file_once(tmp_path, name):
    """Inside one_read_for_writes the second writer uses the lines the first read: the file may
    go in between and both outputs are still those written without the hold. After the block the
    scan reads its file again, and so refuses a file that is gone."""
    path = tmp_path / name
    path.write_bytes(_xyz_text() if name == "scan.xyz" else (REAL / name).read_bytes())
    scan = read_scan(path)
    keep = np.arange(len(scan)) % 3 != 0
    write_scan(scan, keep, tmp_path / f"kept_alone_{name}")
    write_scan(scan, ~keep, tmp_path / f"removed_alone_{name}")
    with one_read_for_writes(scan):
        write_scan(scan, keep, tmp_path / f"kept_{name}")
        path.unlink()   # the second write must not need the file
        write_scan(scan, ~keep, tmp_path / f"removed_{name}")
    assert (tmp_path / f"kept_{name}").read_bytes() == (tmp_path / f"kept_alone_{name}").read_bytes()
    assert (tmp_path / f"removed_{name}").read_bytes() == (tmp_path / f"removed_alone_{name}").read_bytes()
    with pytest.raises(ScanInputError, match="gone since it was read"):
        write_scan(scan, keep, tmp_path / f"again_{name}")


def test_a_converted_output_reads_no_lines_inside_the_hold(tmp_path):
    """Where the output is another format no writer copies lines: the hold reads nothing (the
    file may be gone from the start) and the conversion is the one made without it."""
    path = tmp_path / "scan.ptx"
    path.write_bytes((REAL / "pdal_no-color.ptx").read_bytes())
    scan = read_scan(path)
    keep = np.ones(len(scan), bool)
    write_scan(scan, keep, tmp_path / "alone.ply", output_format="ply")
    path.unlink()
    with one_read_for_writes(scan):
        write_scan(scan, keep, tmp_path / "held.ply", output_format="ply")
    assert (tmp_path / "held.ply").read_bytes() == (tmp_path / "alone.ply").read_bytes()


def _ptx_scan_text(rows: list[str]) -> str:
    header = [str(len(rows)), "1", "0 0 0", "1 0 0", "0 1 0", "0 0 1", "1 0 0 0", "0 1 0 0", "0 0 1 0", "0 0 0 1"]
    return "\n".join(header + rows) + "\n"


@pytest.mark.parametrize("mixed_widths", [False, True])
def test_a_ptx_writes_each_removed_line_as_a_no_return_of_its_own_width(tmp_path, monkeypatch, mixed_widths):
    """Runs of removed lines are written as no-returns at once where the scan's lines are alike,
    line by line where their widths differ; either way each is the no-return of its line's fields."""
    import model.scan_io.line_runs as line_runs

    monkeypatch.setattr(line_runs, "BATCH_BYTES", 40)   # runs of either kind longer than a chunk too
    rng = np.random.default_rng(5)
    rows = [f"{x:.3f} {y:.3f} {z:.3f} 0.4" + (" 10 20 30" if mixed_widths and k % 7 == 0 else "")
            for k, (x, y, z) in enumerate(rng.normal(size=(60, 3)) + 5)]
    path = tmp_path / "scan.ptx"
    path.write_text(_ptx_scan_text(rows))
    scan = read_scan(path)
    keep = rng.random(60) < 0.5
    keep[10:25] = False      # a long run of removed lines
    write_scan(scan, keep, tmp_path / "out.ptx")
    written = (tmp_path / "out.ptx").read_text().splitlines()
    assert written[:10] == path.read_text().splitlines()[:10]
    expected = [row if kept else " ".join(["0", "0", "0", "0.5"] + ["0"] * (len(row.split()) - 4))
                for row, kept in zip(rows, keep)]
    assert written[10:] == expected


def test_a_rigid_ptx_scan_is_judged_in_its_point_lines_own_frame(tmp_path):
    full = read_scan(REAL / "pdal_no-color.ptx")          # every line a return: no copy
    whole, _ = station_points(full, full.stations[0])
    assert len(full.stations[0].index) == len(full) and np.shares_memory(whole, full.source["table"])
    # A rotated, moved scan of 2 x 2 lines, one a no-return: its three returns' own coordinates.
    c, s_ = np.cos(0.3), np.sin(0.3)
    matrix = [[c, s_, 0, 0], [-s_, c, 0, 0], [0, 0, 1, 0], [500000.5, 4000000.25, 100, 1]]
    head = ["2", "2", "500000.5 4000000.25 100", "1 0 0", "0 1 0", "0 0 1"] + [" ".join(map(str, r)) for r in matrix]
    body = ["1.5 2.5 0.5 0.3", "0 0 0 0.5", "-3.25 4 1 0.7", "7 -1.5 2.25 0.9"]
    (tmp_path / "grid.ptx").write_text("\n".join(head + body) + "\n")
    scan = read_scan(tmp_path / "grid.ptx")
    station = scan.stations[0]
    local, _ = station_points(scan, station)
    assert np.array_equal(station.index, [0, 2, 3])
    assert np.array_equal(local, [[1.5, 2.5, 0.5], [-3.25, 4, 1], [7, -1.5, 2.25]])
    assert np.allclose(local, (scan.points[station.index] - station.translation) @ station.rotation, atol=1e-6)
    scaled = read_scan(REAL / "pdal_multiple-and-transform.ptx")
    assert scaled.stations[0].sensor_frame is None               # z scaled by 2: the nearest rotation
    assert scaled.stations[1].sensor_frame is not None


def test_an_xyz_file_with_comments_header_and_indented_rows(tmp_path):
    text = ("# exported\nx y z intensity\n1 2 3 10\n  4 5 6 11\n// note\n\n7 8 9 12\n%end\n")
    path = tmp_path / "scan.xyz"
    path.write_text(text)
    scan = read_scan(path)
    assert np.array_equal(scan.points, [[1, 2, 3], [4, 5, 6], [7, 8, 9]])
    assert scan.source["header_names"] == ["x", "y", "z", "intensity"]
    write_scan(scan, np.array([True, False, True]), tmp_path / "out.xyz")
    assert (tmp_path / "out.xyz").read_text() == text.replace("  4 5 6 11\n", "")
    write_scan(scan, np.ones(3, bool), tmp_path / "marked.xyz", mark=np.array([0, 1, 0], np.uint8))
    marked = (tmp_path / "marked.xyz").read_text().splitlines()
    assert marked[1] == "x y z intensity virtual" and marked[3] == "  4 5 6 11 1" and marked[2] == "1 2 3 10 0"
    path.write_text(text + "1 1 1 1\n")
    with pytest.raises(ScanInputError, match="changed since it was read"):
        write_scan(scan, np.ones(3, bool), tmp_path / "again.xyz")


@pytest.mark.parametrize("body", ["1.5 2 3\n  4 5 6\n7 8.25 9\n10 11 12\n",        # rows one after another
                                  "1.5 2 3\n\n  4 5 6\n7 8.25 9\n10 11 12\n\n"])   # a blank line among them
def test_an_ascii_pcd_keeps_its_rows_verbatim(tmp_path, body):
    header = ("VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 4\nHEIGHT 1\n"
              "VIEWPOINT 0 0 0 1 0 0 0\nPOINTS 4\nDATA ascii\n")
    (tmp_path / "in.pcd").write_text(header + body)
    scan = read_scan(tmp_path / "in.pcd")
    assert np.allclose(scan.points, [[1.5, 2, 3], [4, 5, 6], [7, 8.25, 9], [10, 11, 12]])
    write_scan(scan, np.array([True, False, True, True]), tmp_path / "out.pcd")
    out = (tmp_path / "out.pcd").read_text()
    assert out.endswith("DATA ascii\n1.5 2 3\n7 8.25 9\n10 11 12\n") and "POINTS 3" in out and "WIDTH 3" in out
