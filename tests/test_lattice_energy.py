"""Analytic gradients and Hessians of every energy term against finite differences,
and invariances."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import lattice
from dcone.assembly import BlockAssembler
from lattice.energy import bending_energy, push_potential, rim_potential, stretching_energy

LAT = lattice.hexagon(3)


def _random_state(seed, scale=0.25):
    rng = np.random.default_rng(seed)
    x = LAT.points.copy()
    x[:, 2] = 0.3 * np.sin(x[:, 0]) * np.cos(0.7 * x[:, 1])  # a curved sheet
    return x + scale * rng.standard_normal(x.shape)


TERMS = {
    "stretch": lambda x, h: stretching_energy(x, LAT.edges, 1.3, 1.0, h),
    "bend": lambda x, h: bending_energy(x, LAT.hinges, 0.7, h),
    "rim": lambda x, h: rim_potential(x + np.array([2.0, 0.5, 0.4]), 3.0, 0.3, h),
    "push": lambda x, h: push_potential(0.05 * x, LAT.centre, 0.5, 0.1, 1.0, h),
}


def _fd_check(fn, x, eps=1e-6):
    t = fn(x, True)
    n = x.size
    H = BlockAssembler([t.vertices], len(x)).assemble([t.blocks]).toarray()
    g_fd = np.zeros(n)
    H_fd = np.zeros((n, n))
    for a in range(n):
        xp = x.copy().reshape(-1)
        xm = xp.copy()
        xp[a] += eps
        xm[a] -= eps
        tp, tm = fn(xp.reshape(-1, 3), False), fn(xm.reshape(-1, 3), False)
        g_fd[a] = (tp.energy - tm.energy) / (2 * eps)
        H_fd[:, a] = (tp.gradient - tm.gradient).reshape(-1) / (2 * eps)
    return t.gradient.reshape(-1), g_fd, H, H_fd


@pytest.mark.parametrize("name", list(TERMS))
@pytest.mark.parametrize("seed", [0, 1])
def test_gradient_and_hessian_match_finite_differences(name, seed):
    fn = TERMS[name]
    if name == "push":
        # the push acts on the centre vertex only: differentiate the scaled map
        def fn(x, h, _f=TERMS[name]):
            t = _f(x, h)
            g = 0.05 * t.gradient
            blocks = None if t.blocks is None else 0.05**2 * t.blocks
            return type(t)(t.energy, g, blocks, t.vertices)

    g, g_fd, H, H_fd = _fd_check(fn, _random_state(seed))
    scale = np.abs(g).max()
    assert np.abs(g - g_fd).max() <= 1e-6 * scale
    assert np.abs(H - H_fd).max() <= 1e-5 * np.abs(H).max()
    assert np.allclose(H, H.T, rtol=0, atol=1e-9 * np.abs(H).max())


def test_elastic_energy_invariant_under_rigid_motions():
    x = _random_state(3)
    rot = Rotation.from_rotvec([0.3, -1.1, 0.7]).as_matrix()
    y = x @ rot.T + np.array([1.5, -2.0, 0.3])
    for name in ("stretch", "bend"):
        e0 = TERMS[name](x, False).energy
        assert TERMS[name](y, False).energy == pytest.approx(e0, rel=1e-12)


def test_rim_potential_invariant_under_rotation_about_axis():
    x = _random_state(4) * np.array([4.0, 4.0, 1.0])
    rz = Rotation.from_rotvec([0, 0, 0.9]).as_matrix()
    e0 = rim_potential(x, 5.0, 1e-3).energy
    assert rim_potential(x @ rz.T, 5.0, 1e-3).energy == pytest.approx(e0, rel=1e-12)


def test_flat_sheet_has_no_energy_and_no_force():
    x = LAT.points.copy()
    for term in (stretching_energy(x, LAT.edges), bending_energy(x, LAT.hinges, 1.0)):
        assert term.energy == pytest.approx(0.0, abs=1e-24)
        assert np.abs(term.gradient).max() < 1e-14


def test_rim_kernel_equals_the_array_formula():
    # the energy-and-gradient path and the Hessian path of the compiled pass
    # agree, on points around the rim and one on the axis (both equal to the
    # earlier array formula to 2e-15; the blocks are checked by differences)
    rng = np.random.default_rng(7)
    x = rng.standard_normal((500, 3)) * 20.0
    x[0] = (0.0, 0.0, 1.0)
    fast = rim_potential(x, 13.0, 2e-6)
    full = rim_potential(x, 13.0, 2e-6, hessian=True)
    assert fast.energy == pytest.approx(full.energy, rel=1e-13)
    np.testing.assert_allclose(fast.gradient, full.gradient, rtol=1e-12,
                               atol=1e-14 * np.abs(full.gradient).max())


@pytest.mark.parametrize("d", [1, 3])
def test_block_assembly_equals_a_coo_sum(d):
    # the compiled pattern (row by row) and the scatter against scipy's own
    # duplicate summation, with two terms, repeated vertices across elements
    # and within one (random rows of integers),
    # an isolated vertex and fixed dofs
    import scipy.sparse as sp

    rng = np.random.default_rng(5)
    nv = 40
    conns = [rng.integers(0, nv - 1, size=(30, 4)), rng.integers(0, nv - 1, size=(25, 2))]
    blocks = [rng.standard_normal((len(c), c.shape[1] * d, c.shape[1] * d)) for c in conns]
    free = rng.random(nv * d) > 0.2
    A = BlockAssembler(conns, nv, d, free).assemble(blocks)
    rows, cols, vals = [], [], []
    for c, b in zip(conns, blocks, strict=True):
        dof = (d * c[:, :, None] + np.arange(d)).reshape(len(c), -1)
        rows.append(np.broadcast_to(dof[:, :, None], b.shape).ravel())
        cols.append(np.broadcast_to(dof[:, None, :], b.shape).ravel())
        vals.append(b.ravel())
    ref = sp.coo_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                        shape=(nv * d, nv * d)).tocsr()[free][:, free]
    assert A.has_canonical_format
    assert abs(A - ref).max() <= 1e-14
    assert A.nnz == ref.nnz  # no more entries than the connectivity couples
    # a term given as data already summed (constant parts assembled once), the
    # other scattered onto it: the same matrix; wrong data is refused
    asm = BlockAssembler(conns, nv, d, free)
    first = asm.assemble([blocks[0], None])
    both = asm.assemble([None, blocks[1]], data=first.data.copy())
    assert abs(both - A).max() <= 1e-14
    with pytest.raises(ValueError, match=rf"data must be a writeable contiguous float64 "
                                         rf"array of shape \({asm.nnz},\), got float32 "
                                         rf"\({asm.nnz},\)"):
        asm.assemble(blocks, data=np.zeros(asm.nnz, dtype=np.float32))
    with pytest.raises(ValueError, match=rf"of shape \({asm.nnz},\), got float64 \(3,\)"):
        asm.assemble(blocks, data=np.zeros(3))
    with pytest.raises(ValueError, match="read-only"):
        asm.slots(0)[0] = 0
    # a term without elements (e.g. no rim contact) adds nothing
    empty = np.zeros((0, 3), dtype=np.int64)
    with_empty = BlockAssembler([*conns, empty], nv, d, free)
    B = with_empty.assemble([*blocks, np.zeros((0, 3 * d, 3 * d))])
    assert B.nnz == A.nnz and abs(B - A).max() == 0


def test_bending_through_the_triangles_equals_the_hinge_kernel():
    # the gradient-only path (each triangle's normal once) against the
    # per-hinge kernel, on curved noisy states and a larger lattice
    lat = lattice.hexagon(6)
    tri = (lat.triangles, lat.hinge_triangles)
    # every hinge's two triangles are mesh triangles (same orientation): the rows
    # hinge_triangles names are cyclic rotations of (i, j, k) and (j, i, l)
    def canon(t):
        return tuple(np.roll(t, -int(np.argmin(t))))

    h, ht = lat.hinges, lat.hinge_triangles
    assert all(canon(lat.triangles[a]) == canon(h[n, [0, 1, 2]])
               and canon(lat.triangles[b]) == canon(h[n, [1, 0, 3]])
               for n, (a, b) in enumerate(ht))
    rng = np.random.default_rng(7)
    for _ in range(3):
        x = lat.points.copy()
        x[:, 2] = 0.2 * np.sin(0.5 * x[:, 0]) * np.cos(0.3 * x[:, 1])
        x += 0.1 * rng.standard_normal(x.shape)
        ref = bending_energy(x, lat.hinges, 0.7)
        got = bending_energy(x, lat.hinges, 0.7, triangles=tri)
        assert got.energy == pytest.approx(ref.energy, rel=1e-13)
        assert np.abs(got.gradient - ref.gradient).max() <= 1e-13 * np.abs(ref.gradient).max()


def test_bending_blocks_written_into_a_given_buffer():
    # the Newton solve's path: energy and gradient per triangle, the blocks into
    # the assembler's reusable buffer -- the same numbers as a fresh call
    lat = lattice.hexagon(5)
    x = lat.points + 0.1 * np.random.default_rng(8).standard_normal(lat.points.shape)
    ref = bending_energy(x, lat.hinges, 0.7, True)
    conn = [lat.edges, lat.hinges]
    asm = BlockAssembler(conn, lat.n_vertices)
    buf = asm.block_buffer(1)
    assert buf.shape == (len(lat.hinges), 12, 12) and asm.block_buffer(1) is buf
    got = bending_energy(x, lat.hinges, 0.7, True, (lat.triangles, lat.hinge_triangles), buf)
    assert got.blocks is buf
    assert np.array_equal(got.blocks, ref.blocks)
    assert got.energy == pytest.approx(ref.energy, rel=1e-13)
    assert np.abs(got.gradient - ref.gradient).max() <= 1e-13 * np.abs(ref.gradient).max()
    with pytest.raises(ValueError) as err:
        bending_energy(x, lat.hinges, 0.7, True, out=np.empty((3, 12, 12)))
    assert str(err.value) == (f"out must be a C-contiguous float64 array of shape "
                              f"({len(lat.hinges)}, 12, 12), got float64 (3, 12, 12)")
