import pytest

from spheropoly.cli import main


def test_shape_info_prints_numbers(capsys):
    assert main(["shape", "info", "cow"]) == 0
    out = capsys.readouterr().out
    for word in ("core vertices", "area A", "second moment", "bounding radius", "Hausdorff",
                 "centroid"):
        assert word in out


def test_shape_show_writes_png(tmp_path):
    out = tmp_path / "cow.png"
    assert main(["shape", "show", "cow", "--out", str(out)]) == 0
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert out.stat().st_size > 20_000


@pytest.mark.parametrize("argv, words", [
    (["shape", "info", "nothing-here.svg"], "nothing-here.svg: no such file"),
    (["shape", "info", "square", "--radius", "5"], "too large"),
    (["shape", "info", "cow", "--radius", "-1"], "radius"),
])
def test_bad_input_exit_2(capsys, argv, words):
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert words in err and err.count("\n") == 0 and err.startswith("spheropoly: error:")


def test_bad_input_writes_nothing(tmp_path, capsys):
    out = tmp_path / "keep.png"
    out.write_bytes(b"old")
    assert main(["shape", "show", "cow", "--radius", "9", "--out", str(out)]) == 2
    assert out.read_bytes() == b"old"
    assert main(["shape", "show", "cow", "--out", str(tmp_path / "x" / "y.png")]) == 2
    assert list(tmp_path.iterdir()) == [out]
