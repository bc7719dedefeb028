"""The noise generator: xoshiro256** and splitmix64 against published reference outputs, the C
library against its Python mirror bit for bit, its statistics, its state, and the plant's use."""

from __future__ import annotations

import ctypes
import json

import numpy as np
import pytest

from softfmu.errors import ParameterError
from softfmu.runtime import driver, noise
from softfmu.runtime.noise import NormalGenerator

needs_c = pytest.mark.skipif(driver.shared() is None, reason="no C compiler: no runtime library")


def test_splitmix64_reference_outputs() -> None:
    """splitmix64 (Vigna's splitmix64.c) from 1234567, and the xoshiro seeding from
    1477776061723855037 as published with the reference implementations' test vectors."""
    x, out = 1234567, []
    for _ in range(5):
        x, z = noise.splitmix64(x)
        out.append(z)
    assert out == [6457827717110365317, 3203168211198807973, 9817491932198370423,
                   4593380528125082431, 16408922859458223821]  # fmt: skip
    assert noise.seed_state(1477776061723855037) == [
        1985237415132408290, 2979275885539914483, 13511426838097143398, 8488337342461049707
    ]  # fmt: skip


def test_xoshiro256starstar_reference_outputs() -> None:
    """The first ten outputs of xoshiro256** 1.0 from the state {1, 2, 3, 4}."""
    expected = [11520, 0, 1509978240, 1215971899390074240, 1216172134540287360,
                607988272756665600, 16172922978634559625, 8476171486693032832,
                10595114339597558777, 2904607092377533576]  # fmt: skip
    s = [1, 2, 3, 4]
    assert [noise.xoshiro_next(s) for _ in expected] == expected


@needs_c
def test_c_generator_is_the_published_algorithm() -> None:
    lib = driver.shared()
    r = noise._Rng()
    r.s[:] = [1, 2, 3, 4]
    assert [lib.sf_rng_next(ctypes.byref(r)) for _ in range(4)] == [11520, 0, 1509978240, 1215971899390074240]
    for seed in (0, 1, 1477776061723855037, 2**64 - 1):
        lib.sf_rng_seed(ctypes.byref(r), seed)
        assert list(r.s) == noise.seed_state(seed)


@needs_c
@pytest.mark.parametrize("seed", [0, 1, 42, 2**63 + 12345, 2**64 - 1])
def test_c_and_python_mirror_bit_identical(seed: int) -> None:
    """Same normals bit for bit (as raw 64-bit patterns) over 20 000 draws in uneven chunks,
    and the same state after."""
    c, py = NormalGenerator(seed), NormalGenerator(seed, native=False)
    assert c.native and not py.native
    for n in (1, 7, 2992, 0, 17000):
        a, b = c.normals(n), py.normals(n)
        assert a.view(np.uint64).tolist() == b.view(np.uint64).tolist()
    assert c.state == py.state
    lib = driver.shared()
    r = noise._Rng()
    lib.sf_rng_seed(ctypes.byref(r), seed)
    one = [lib.sf_rng_normal(ctypes.byref(r)) for _ in range(5)]
    assert one == NormalGenerator(seed, native=False).normals(5).tolist()


def test_first_normals_from_seed_zero() -> None:
    """The documented first values (docs/numerics.md), from the two uniforms by hand."""
    s = noise.seed_state(0)
    assert s == [0xE220A8397B1DCDAF, 0x6E789E6AA1B965F4, 0x06C45D188009454F, 0xF88BB8A8724C81EC]
    t = list(s)
    w1, w2 = noise.xoshiro_next(t), noise.xoshiro_next(t)
    u1, u2 = ((w1 >> 11) + 1) / 2**53, ((w2 >> 11) + 1) / 2**53
    assert 0 < u1 <= 1 and 0 < u2 <= 1
    z = NormalGenerator(0).normals(1)[0]
    assert z == np.sqrt(-2 * np.log(u1)) * np.cos(6.283185307179586 * u2)


@pytest.mark.parametrize("native", [None, False])
def test_statistics(native: bool | None) -> None:
    """Mean, variance, skewness, kurtosis and the normal CDF at a few points: 200 000 draws,
    tolerances of ~5 standard errors."""
    z = NormalGenerator(7, native=native).normals(200_000 if native is None else 40_000)
    n = z.size
    se = 1 / np.sqrt(n)
    assert abs(z.mean()) < 5 * se
    assert abs(z.var() - 1) < 5 * np.sqrt(2) * se
    assert abs(np.mean(z**3)) < 5 * np.sqrt(15) * se
    assert abs(np.mean(z**4) - 3) < 5 * np.sqrt(96) * se
    from math import erf, sqrt

    for x in (-2.0, -1.0, 0.0, 0.5, 1.5):
        p = 0.5 * (1 + erf(x / sqrt(2)))
        assert abs(np.mean(z <= x) - p) < 5 * np.sqrt(p * (1 - p)) * se


def test_state_save_restore_and_json() -> None:
    g = NormalGenerator(3)
    g.normals(11)
    st = json.loads(json.dumps(g.state))
    a = g.normals(6)
    g.normals(3)
    g.state = st
    assert np.array_equal(g.normals(6), a)
    py = NormalGenerator(0, native=False)
    py.state = st
    assert np.array_equal(py.normals(6), a)


@needs_c
def test_block_drawn_ahead_does_not_show() -> None:
    """The C generator draws a block of normals ahead: whatever the split into calls (across
    the block's end, longer than a block), the numbers and the state after every call are the
    Python mirror's, which draws one at a time; a state set mid-block continues from it."""
    c, py = NormalGenerator(11), NormalGenerator(11, native=False)
    for n in (24, 24, noise._BLOCK - 50, 49, 1, 2, 0, 3 * noise._BLOCK + 5, 24, noise._BLOCK):
        assert c.normals(n).view(np.uint64).tolist() == py.normals(n).view(np.uint64).tolist()
        assert c.state == py.state
    c.normals(5)
    c.state = py.state
    assert np.array_equal(c.normals(30), py.normals(30))


def test_bad_seed_and_state_refused() -> None:
    for bad in (-1, 2**64, 1.5):
        with pytest.raises(ParameterError, match="seed must be an integer"):
            NormalGenerator(bad)  # type: ignore[arg-type]
    g = NormalGenerator(0)
    with pytest.raises(ValueError, match="4 words"):
        g.state = [1, 2, 3]
    with pytest.raises(ValueError, match="not all 0"):
        g.state = [0, 0, 0, 0]


def test_plant_draws_both_blocks_every_point() -> None:
    """The plant's measured outputs are x + std · the generator's normals, 2 nq per point from
    the seed (q block then q̇ block), whatever the stds are; state save/restore continues the
    stream exactly."""
    from softfmu.models import AffinePendulum
    from softfmu.params import AffinePendulumParams
    from softfmu.sim.plant import Noise, Plant

    model = AffinePendulum(AffinePendulumParams(m=1.0, L0=1.0, k=1.0, beta=0.1, D=0.1, g=(0.0, -9.81)))
    n = model.nq
    p = Plant(model, np.full(n, 0.3), np.zeros(n), noise=Noise(0.01, 0.0, seed=5))
    w = NormalGenerator(5, native=False).normals(6 * n).reshape(3, 2 * n)
    assert np.array_equal(p.q, p.q_true + 0.01 * w[0, :n]) and np.array_equal(p.qd, p.qd_true)
    saved = p.get_state()
    assert json.loads(json.dumps(saved.rng)) == saved.rng
    p.step(1e-3)
    y1 = p.y.copy()
    assert np.array_equal(p.q, p.q_true + 0.01 * w[1, :n])
    p.step(1e-3)
    assert np.array_equal(p.q, p.q_true + 0.01 * w[2, :n])
    p.set_state(saved)
    p.step(1e-3)
    assert np.array_equal(p.y, y1)
