"""The dump reader on real LIGGGHTS output: column orders, one file vs one file per frame."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from cfdem_collapse.output.dumps import DumpFormatError, read_frames
from tests.conftest import free_grains, liggghts

# Eight grains falling freely from rest for 400 steps, dumped three ways.
SCRIPT = (
    free_grains()
    + """fix grav all gravity 9.81 vector 0 -1 0
fix integr all nve/sphere
dump a all custom 100 one_file.dump id type x y z vx vy vz radius
dump b all custom 100 per_frame.*.dump vy radius id x type z y vx vz
dump_modify b sort id
run 1100
"""
)


@pytest.fixture(scope="module")
def dumps(tmp_path_factory: pytest.TempPathFactory) -> Path:
    folder = tmp_path_factory.mktemp("dumps")
    (folder / "in.test").write_text(SCRIPT)
    liggghts(folder, "-in", "in.test")
    return folder


@pytest.mark.solver
def test_one_file_and_per_frame_files_agree(dumps: Path) -> None:
    one = list(read_frames(dumps / "one_file.dump"))
    per = list(read_frames(dumps, pattern="per_frame.*.dump"))  # natural order: 200 before 1000
    assert [f.step for f in one] == [f.step for f in per] == list(range(0, 1101, 100))
    for a, b in zip(one, per, strict=True):
        order = np.argsort(a["id"])
        for name in ("x", "y", "z", "vx", "vy", "radius"):
            assert np.allclose(a[name][order], b[name], rtol=1e-5, atol=1e-12), name
        assert np.allclose(a.box, b.box)


@pytest.mark.solver
def test_values_are_free_fall(dumps: Path) -> None:
    """Grains released at rest: v_y = -g t and y drops by g t^2 / 2 (no contact in 11 ms)."""
    frames = list(read_frames(dumps / "one_file.dump"))
    t = (frames[-1].step - frames[0].step) * 1e-5
    assert len(frames[0]) > 0 and len(frames[0]) == len(frames[-1])
    assert np.allclose(frames[-1]["vy"], -9.81 * t, rtol=1e-3)
    drop = frames[0]["y"] - frames[-1]["y"]
    assert np.allclose(drop, 0.5 * 9.81 * t**2, rtol=1e-2)


@pytest.mark.solver
def test_malformed_dump_is_refused(tmp_path: Path, dumps: Path) -> None:
    text = (dumps / "one_file.dump").read_text()
    bad = tmp_path / "dump.bad"
    bad.write_text(text.replace("ITEM: NUMBER OF ATOMS", "ITEM: NUMBER OF GRAINS", 1))
    with pytest.raises(DumpFormatError, match="malformed frame header"):
        list(read_frames(bad))
    truncated = tmp_path / "dump.truncated"
    truncated.write_text(text[: len(text) - 200])  # inside an atom line
    with pytest.raises(DumpFormatError, match="ends inside a line"):
        list(read_frames(truncated))
    truncated.write_text(text[: text.rindex("\n", 0, len(text) - 200) + 1])  # at a line's end: atoms missing
    with pytest.raises(DumpFormatError, match="values for"):
        list(read_frames(truncated))
