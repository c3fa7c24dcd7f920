"""The in-process LIGGGHTS host (cfdem_collapse.coupler.dem_library, .isolation) against Debian's real libliggghts.so.3.

Each test plays the CFD side of a CFDEM coupling by hand: read x/v/radius/tags, write dragforce
(and Ksl, uf for couple/cfd/force/implicit) in the same local order, advance N DEM steps, repeat.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from cfdem_collapse.coupler.dem_library import Liggghts, LiggghtsError
from cfdem_collapse.coupler.isolation import check_script, run_isolated, screen_error

#: These tests host libliggghts in the test process. It links Debian's VTK 9.1, whose symbols clash
#: with the PyPI VTK that pyvista loads (a segfault in whichever comes second), so they run in a
#: pytest session of their own (see the Makefile's test target).
pytestmark = [pytest.mark.solver, pytest.mark.liggghts_library]


G = 9.81


def _script(
    *,
    box: tuple[float, float, float],
    boundary: str = "p p p",
    force_fix: str = "couple/cfd/force/implicit",
    skin: float = 2e-5,
    sort: str = "1000 0.0",
    dt: float = 1e-5,
    gravity: bool = True,
) -> str:
    """A granular box with the two CFDEM coupling fixes; atoms are added by the caller."""
    lx, ly, lz = box
    lines = [
        "units si",
        "atom_style granular",
        f"atom_modify map array sort {sort}",
        f"boundary {boundary}",
        "newton off",
        "communicate single vel yes",
        f"region box block 0 {lx} 0 {ly} 0 {lz} units box",
        "create_box 1 box",
        f"neighbor {skin} bin",
        "neigh_modify delay 0",
        "fix m1 all property/global youngsModulus peratomtype 5e6",
        "fix m2 all property/global poissonsRatio peratomtype 0.45",
        "fix m3 all property/global coefficientRestitution peratomtypepair 1 0.3",
        "fix m4 all property/global coefficientFriction peratomtypepair 1 0.5",
        "pair_style gran model hertz tangential history",
        "pair_coeff * *",
        f"timestep {dt}",
    ]
    tail = [
        *(["fix grav all gravity 9.81 vector 0.0 -1.0 0.0"] if gravity else []),
        "fix integr all nve/sphere",
        "fix cfd all couple/cfd couple_every 0 mpi",
        f"fix cfd2 all {force_fix}",
    ]
    return "\n".join(lines + ["#ATOMS"] + tail) + "\n"


def _one_sphere(tmp_path: Path, d: float, rho: float, force_fix: str, dt: float = 1e-5) -> Liggghts:
    script = _script(box=(0.01, 0.01, 0.01), force_fix=force_fix, dt=dt, skin=1e-3).replace(
        "#ATOMS",
        f"create_atoms 1 single 0.005 0.005 0.005 units box\nset atom 1 diameter {d} density {rho}",
    )
    (tmp_path / "in.sphere").write_text(script)
    lmp = Liggghts(tmp_path, tmp_path / "screen.txt")
    lmp.file("in.sphere")
    lmp.run(0)
    return lmp


def _discrete_stokes(v_t: float, tau: float, dt: float, n: int) -> np.ndarray:
    """v after each of n velocity-Verlet steps of m dv/dt = m g - Ksl v as nve/sphere + couple/cfd/force/implicit
    integrate it: half kick with f_n, drift, f_{n+1} = m g - Ksl v_{n+1/2} (post_force), half kick."""
    out = np.empty(n)
    v, f = 0.0, v_t / tau  # per unit mass; setup evaluates f with v = 0
    for i in range(n):
        v_half = v + 0.5 * dt * f
        f = (v_t - v_half) / tau
        v = v_half + 0.5 * dt * f
        out[i] = v
    return out


# ---------------------------------------------------------------- (a) Stokes settling, implicit Ksl
@pytest.mark.parametrize(
    ("mu", "n_couple", "label"),
    [(1e-4, 100, "tau >> N dt"), (3000 * 1e-8 / (18 * 1e-4), 100, "tau = N dt / 10")],
    ids=["slow", "stiff"],
)
def test_stokes_settling_with_implicit_ksl(tmp_path: Path, mu: float, n_couple: int, label: str) -> None:
    d, rho, dt = 1e-4, 3000.0, 1e-5
    mass = rho * math.pi / 6 * d**3
    ksl = 3 * math.pi * mu * d
    tau = mass / ksl
    v_t = rho * G * d**2 / (18 * mu)
    assert v_t == pytest.approx(G * tau)
    n_total = max(round(12 * tau / dt / n_couple), 10) * n_couple  # >= 12 tau, whole couplings
    # sample the transient at DEM-step resolution: pre-no chunks reproduce one long run exactly
    chunk = n_couple if tau > 5 * n_couple * dt else 5
    samples: dict[int, float] = {}

    with _one_sphere(tmp_path, d, rho, "couple/cfd/force/implicit") as lmp:
        assert lmp.radii()[0] == pytest.approx(d / 2)
        step = 0
        while step < n_total:
            if step % n_couple == 0:  # coupling exchange: the host's Stokes drag model
                lmp.positions(), lmp.velocities(), lmp.radii()
                lmp.set_coupling(np.zeros((1, 3)), np.array([ksl]), np.zeros((1, 3)))
            lmp.run(chunk)
            step += chunk
            v = lmp.velocities()[0]
            samples[step] = -v[1]
            assert v[0] == 0.0 and v[2] == 0.0
            assert -v[1] <= v_t * (1 + 1e-9), f"{label}: overshoot, implicit drag unstable"
        assert lmp.step == n_total

    # terminal velocity within 1 % (actually far better)
    assert samples[n_total] == pytest.approx(v_t, rel=1e-2)
    assert samples[n_total] == pytest.approx(v_t, rel=1e-4)
    # transient: the exact discrete scheme, and the continuous solution within its O(dt/tau) error
    discrete = _discrete_stokes(v_t, tau, dt, n_total)
    tol_continuous = 2e-3 if dt / tau < 1e-2 else 3e-2
    for k in (0.5, 1.0, 2.0, 5.0):
        n = round(k * tau / dt / chunk) * chunk
        t = n * dt
        assert samples[n] == pytest.approx(discrete[n - 1], rel=1e-9, abs=1e-15)
        assert samples[n] == pytest.approx(v_t * (1 - math.exp(-t / tau)), abs=tol_continuous * v_t)


# ---------------------------------------------------------------- (b) explicit dragforce = +m g
@pytest.mark.parametrize("first", ["pre yes", "update_force", "plain"])
def test_explicit_dragforce_holds_particle(tmp_path: Path, first: str) -> None:
    """dragforce = +m g balances gravity exactly; the first half-kick after a change uses the old force
    unless the first run has pre yes or the force is updated ('plain': v = -g dt / 2, then constant)."""
    d, rho = 1e-4, 3000.0
    mass = rho * math.pi / 6 * d**3
    with _one_sphere(tmp_path, d, rho, "couple/cfd/force") as lmp:  # after run 0: f = -m g
        x0 = lmp.positions()
        with pytest.raises(LiggghtsError, match="Ksl"):  # no Ksl/uf with the explicit fix
            lmp.set_coupling(np.zeros((1, 3)), np.zeros(1), np.zeros((1, 3)))
        for i in range(20):
            lmp.set_coupling(np.array([[0.0, mass * G, 0.0]]), update_force=first == "update_force")
            lmp.run(100, pre=first == "pre yes" and i == 0)
        v_expected = -0.5 * G * lmp.dt if first == "plain" else 0.0
        assert lmp.velocities()[0, 1] == pytest.approx(v_expected, abs=1e-15)
        assert np.abs(lmp.velocities()[0, [0, 2]]).max() == 0.0
        drift = 0.0 if first != "plain" else abs(v_expected) * lmp.dt * 2000
        assert np.abs(lmp.positions() - x0).max() == pytest.approx(drift, rel=1e-6, abs=1e-15)
        assert lmp.fix_array("dragforce")[0, 1] == pytest.approx(mass * G)
        # zero drag again: free fall for 1000 steps
        v0 = lmp.velocities()[0, 1]
        lmp.set_coupling(np.zeros((1, 3)), update_force=True)
        lmp.run(1000)
        assert lmp.velocities()[0, 1] - v0 == pytest.approx(-G * 1000 * lmp.dt, rel=1e-9)


def test_coupling_values_written_before_first_run_are_refused(tmp_path: Path) -> None:
    d, rho = 1e-4, 3000.0
    script = _script(box=(0.01, 0.01, 0.01)).replace(
        "#ATOMS", f"create_atoms 1 single 0.005 0.005 0.005 units box\nset atom 1 diameter {d} density {rho}"
    )
    (tmp_path / "in.sphere").write_text(script)
    with Liggghts(tmp_path, tmp_path / "screen.txt") as lmp:
        lmp.file("in.sphere")
        assert lmp.fix_vector("Ksl").shape == (1,)  # exists already...
        with pytest.raises(LiggghtsError, match="first run"):
            lmp.set_coupling(np.zeros((1, 3)), np.ones(1), np.zeros((1, 3)))
        lmp.run(0)  # ...but only from here on do written values stick
        lmp.set_coupling(np.zeros((1, 3)), np.ones(1) * 1e-8, np.zeros((1, 3)))
        lmp.run(0)
        assert lmp.fix_vector("Ksl")[0] == 1e-8


# ---------------------------------------------------------------- (c) alignment under re-sorting
def test_per_atom_arrays_follow_atoms_through_sorting(tmp_path: Path) -> None:
    """Each particle relaxes to its own uf_x = 0.5 m/s * tag / n while atoms are re-sorted.

    One particle per (y, z) lane, so they never touch; sort bins span 2 x 2 lanes and 4 bins in x, so
    the particles of a (y, z) column are ordered by x, which changes as they move at different speeds
    (sort at every re-neighboring).
    """
    d, rho, dt, pitch = 1e-3, 2500.0, 5e-6, 1.5e-3
    ny, nz, lx = 16, 24, 0.012
    n = ny * nz
    rng = np.random.default_rng(7)
    xs = rng.uniform(0.0, lx, n)
    atoms = [
        f"create_atoms 1 single {xs[j * nz + k]:.6e} {(j + 0.5) * pitch:.6e} {(k + 0.5) * pitch:.6e} units box"
        for j in range(ny)
        for k in range(nz)
    ]
    atoms.append(f"set group all diameter {d} density {rho}")
    script = _script(box=(lx, ny * pitch, nz * pitch), skin=2.5e-4, sort=f"1 {2 * pitch}", dt=dt, gravity=False)
    (tmp_path / "in.lanes").write_text(script.replace("#ATOMS", "\n".join(atoms)))

    mass = rho * math.pi / 6 * d**3
    ksl = mass / (20 * dt)  # relaxation time 20 DEM steps; a coupling interval is 50
    n_couple, n_exchanges = 50, 60
    u_max = 0.5
    order_changes = 0
    with Liggghts(tmp_path, tmp_path / "screen.txt") as lmp:
        lmp.file("in.lanes")
        lmp.run(0)
        assert lmp.n_atoms == lmp.n_local == n
        previous = lmp.tags()
        for _ in range(n_exchanges):
            tags = lmp.tags()
            order_changes += not np.array_equal(tags, previous)
            previous = tags
            uf = np.zeros((n, 3))
            uf[:, 0] = u_max * tags / n
            lmp.set_coupling(np.zeros((n, 3)), np.full(n, ksl), uf)
            lmp.run(n_couple)
        tags, v = lmp.tags(), lmp.velocities()
        assert np.array_equal(np.sort(tags), np.arange(1, n + 1))
        assert order_changes >= 10, "atoms were not re-sorted: the test would prove nothing"
        assert not np.array_equal(tags, np.sort(tags))
        # the per-atom values travelled with the atoms: every particle at its own uf_x
        np.testing.assert_allclose(v[:, 0], u_max * tags / n, rtol=0, atol=1e-9)
        assert np.abs(v[:, 1:]).max() < 1e-12
        # fix arrays read back in the current local order match the tags they were written for
        np.testing.assert_allclose(lmp.fix_array("uf")[:, 0], u_max * tags / n, rtol=0, atol=0)


# ---------------------------------------------------------------- run chunking, errors
def test_pre_no_chunks_reproduce_one_long_run(tmp_path: Path) -> None:
    """2000 steps of a colliding granular gas: 1 x run 2000 == 200 x run 10 pre no, bit for bit."""
    a, nx = 1.5e-3, 8
    script = _script(box=(nx * a, 0.03, nx * a), boundary="p f p", skin=3e-4, dt=5e-6, sort="1 0.0").replace(
        "#ATOMS",
        f"lattice sc {a}\nregion fill block 0 {nx} 1 12 0 {nx} units lattice\ncreate_atoms 1 region fill\n"
        "set group all diameter 0.001 density 2500\n"
        "fix floor all wall/gran model hertz tangential history primitive type 1 yplane 0.0\n"
        "fix ceil all wall/gran model hertz tangential history primitive type 1 yplane 0.03\n"
        "compute cn all contact/atom\ncompute ncont all reduce sum c_cn\n"
        "thermo_style custom step atoms ke c_ncont\nthermo 100",
    )
    (tmp_path / "in.gas").write_text(script)

    def trajectory(chunks: int, steps: int, pre: bool | None) -> tuple[np.ndarray, np.ndarray, int]:
        with Liggghts(tmp_path, tmp_path / f"screen_{chunks}_{pre}.txt") as lmp:
            lmp.file("in.gas")
            v0 = np.random.default_rng(3).normal(0.0, 0.3, (lmp.n_local, 3))
            lmp.write_atom_array("v", v0)  # creation order = tag order before the first run
            lmp.run(0)
            for _ in range(chunks):
                lmp.run(steps, pre=pre)
            order = np.argsort(lmp.tags())
            return lmp.positions()[order], lmp.velocities()[order], lmp.step

    x1, v1, s1 = trajectory(1, 2000, None)
    x2, v2, s2 = trajectory(200, 10, None)  # auto: pre no
    assert s1 == s2 == 2000
    assert np.array_equal(x1, x2) and np.array_equal(v1, v2)
    assert np.abs(v1).max() > 0.1  # still moving
    contacts = [
        float(m[3])
        for m in (line.split() for line in (tmp_path / "screen_1_None.txt").read_text().splitlines())
        if len(m) == 4 and m[0].isdigit()
    ]
    assert len(contacts) >= 20 and max(contacts) > 10  # and colliding (contact/atom summed over atoms)


def test_script_errors_are_reported_from_a_child_process(tmp_path: Path) -> None:
    good = _script(box=(0.01, 0.01, 0.01)).replace(
        "#ATOMS", "create_atoms 1 single 0.005 0.005 0.005 units box\nset atom 1 diameter 1e-4 density 3000"
    )
    (tmp_path / "in.good").write_text(good)
    assert check_script("in.good", tmp_path, tmp_path / "good.txt") == 1
    (tmp_path / "in.bad").write_text(good.replace("map array ", ""))
    with pytest.raises(LiggghtsError, match="requires an 'atom_modify map'"):
        check_script("in.bad", tmp_path, tmp_path / "bad.txt")
    assert "ERROR" in (screen_error(tmp_path / "bad.txt") or "")


# ---------------------------------------------------------------- the screen file of many short runs
def _gas_script(tmp_path: Path) -> str:
    """A few grains falling in a box, thermo every 100 steps: the screen of a run of short runs."""
    script = _script(box=(0.01, 0.01, 0.01), force_fix="couple/cfd/force").replace(
        "#ATOMS",
        "create_atoms 1 single 0.003 0.005 0.005 units box\ncreate_atoms 1 single 0.007 0.005 0.005 units box\n"
        "set group all diameter 1e-3 density 2500\nthermo_style custom step atoms ke\nthermo 100",
    )
    (tmp_path / "in.two").write_text(script)
    return "in.two"


def _is_number(word: str) -> bool:
    try:
        float(word)
    except ValueError:
        return False
    return True


def _compact_then_fail(cwd: str, log: str, script: str) -> None:
    """Runs, a compaction, more runs, then a command LIGGGHTS ends the process on."""
    with Liggghts(Path(cwd), Path(log)) as lmp:
        lmp.file(script)
        for _ in range(30):
            lmp.run(10)
        lmp.compact_screen()
        for _ in range(30):
            lmp.run(10)
        lmp.command("fix bad all no_such_style")


def test_compacted_screen_keeps_messages_and_the_last_thermo_row(tmp_path: Path) -> None:
    """60 runs of 10 steps with a print between: after each compaction the file holds the messages (the
    print's, once) and a thermo row, the one of the current step, under one header; runs go on after them."""
    log = tmp_path / "screen.txt"
    with Liggghts(tmp_path, log) as lmp:
        lmp.file(_gas_script(tmp_path))
        rows = []
        for chunk in range(2):
            for k in range(30):
                lmp.run(10)
                if k == 10:
                    lmp.command(f'print "marker {chunk}"')
            lmp.flush()
            raw = log.read_bytes()
            lmp.compact_screen()
            text = log.read_bytes()
            assert raw.count(b"Loop time of") >= 30 and len(text) < len(raw) / 2
            assert b"Loop time of" not in text and b"CFD Coupling established" not in text and b"\0" not in text
            lines = text.decode().splitlines()
            headers = [line for line in lines if line.split()[:1] == ["Step"]]
            rows = [words for words in map(str.split, lines) if words and all(map(_is_number, words))]
            assert len(headers) == 1
            assert [int(r[0]) for r in rows][-1] == lmp.step == 300 * (chunk + 1)  # the last row, last
            assert [line for line in lines if "marker" in line and "print" not in line] == [
                f"marker {i}" for i in range(chunk + 1)
            ]
        assert len(rows) == 2 and [int(r[1]) for r in rows] == [2, 2]  # step, atoms
        log.unlink()  # a screen file removed while the run goes on: the compaction passes, the run goes on
        lmp.compact_screen()
        lmp.run(10)
        assert lmp.step == 610


def test_an_error_after_a_compaction_is_still_reported(tmp_path: Path) -> None:
    script = _gas_script(tmp_path)
    log = tmp_path / "screen.txt"
    with pytest.raises(LiggghtsError, match="no_such_style|Invalid fix style"):
        run_isolated(_compact_then_fail, str(tmp_path), str(log), script, screens=[log])
    assert "ERROR" in (screen_error(log) or "") and b"\0" not in log.read_bytes()
    # the runs after the compaction, not yet compacted (LIGGGHTS' exit sometimes adds a garbled copy of the ERROR line)
    assert log.read_text(errors="replace").count("Loop time of") == 30
