"""Fixtures of the study tests: the miniature study's spec and a real single-node Slurm cluster."""

from __future__ import annotations

import os
from collections.abc import Iterator
from pathlib import Path

import pytest

from tests.study import slurm_cluster

#: Four tiny dry members (two Young's moduli x two seeds; FM at h_i = 6 d_p, 100x softer than FM so that the
#: DEM step is 10x longer, 0.14 s = 4 t_F of release) and one with an invalid scene (a column taller than the
#: box's pour height allows): it is reported, the others run.
#: The miniature studies' base and [set] fields (a spec adds its name, more [set] fields and its members).
MINI_BASE = """\
[base]
regime = "free-fall"
size = "M"
resolution = 6

[set]
numerics.end_time = 0.14
numerics.n_frames = 14
"""
MINI_SPEC = (
    """\
name = "mini"
description = "four tiny dry members (two E x two seeds) and an invalid one"
reference = "FM-r6-E2.5e6-s1"

"""
    + MINI_BASE
    + """
[[members]]
particles.youngs_modulus = 2.5e6
numerics.seed = 1

[[members]]
particles.youngs_modulus = 2.5e6
numerics.seed = 2

[[members]]
particles.youngs_modulus = 5e6
numerics.seed = 1

[[members]]
particles.youngs_modulus = 5e6
numerics.seed = 2

[[members]]
particles.youngs_modulus = 5e6
numerics.seed = 3
column.h_i = 100.0
"""
)
INVALID = "FM-r6-E5e6-s3-h100"


@pytest.fixture(scope="session")
def mini_spec(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("spec") / "mini.toml"
    path.write_text(MINI_SPEC)
    return path


@pytest.fixture(scope="session")
def slurm(tmp_path_factory: pytest.TempPathFactory) -> Iterator[dict[str, str]]:
    """A running single-node cluster; yields the environment (SLURM_CONF) its clients need."""
    absent = slurm_cluster.missing()
    if absent:
        pytest.skip(f"Slurm/munge binaries not installed ({', '.join(absent)}): `make setup` installs slurm-wlm munge")
    if os.geteuid() != 0:
        pytest.skip("the test cluster's slurmd must run as root")
    cluster = slurm_cluster.start(tmp_path_factory.mktemp("slurm"))
    try:
        yield {**os.environ, **cluster.env}
    finally:
        slurm_cluster.stop(cluster)
