"""``hhr spray`` subcommands."""
from hhr.cli import main


def test_spray_image_writes_png_and_rejects_bad_input(tmp_path, capsys):
    out = tmp_path / "cube.png"
    assert main(["spray", "image", "cube", str(out), "--view=-0.3,-0.3,-1"]) == 0
    assert out.read_bytes()[:4] == b"\x89PNG"
    assert main(["spray", "image", "no-such-target", str(tmp_path / "x.png")]) == 2
    assert "no such mesh file" in capsys.readouterr().err
    assert main(["spray", "image", "cube", str(tmp_path / "y.png"), "--view=1,0"]) == 2
