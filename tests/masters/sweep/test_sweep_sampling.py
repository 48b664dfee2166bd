"""[sample]: sampler versions. "escmrac-1" (the default, what tables were written with before
versions were named) draws exactly what the hand-written samplers drew, so an old table resumes
with its samples; "qmc-1" is scipy.stats.qmc (Latin hypercube, Sobol') and numpy's Generator,
seeded."""

from __future__ import annotations

import textwrap

import numpy as np
import pytest
from scipy.stats import qmc

from escmrac.masters.sweep.spec import load_spec

HEAD = """
[sweep]
engine = "monolithic"
stop_time = 1.5
"""
RANGES = """
[sample.ranges]
"ContactEnvironment.k_e" = { low = 1.0, high = 3.0 }
"EscMracController.g[0]" = { low = 1e6, high = 1e10, scale = "log" }
"EscMracController.mimo" = { choices = [true, false] }
"""


def spec(tmp_path, method, count, seed, sampler=None, name="s.toml"):
    line = f'sampler = "{sampler}"\n' if sampler else ""
    text = HEAD + f'[sample]\n{line}method = "{method}"\ncount = {count}\nseed = {seed}\n' + RANGES
    path = tmp_path / name
    path.write_text(textwrap.dedent(text))
    return load_spec(path)


def points(s):
    runs = s.runs()
    k = np.array([r.values["ContactEnvironment.k_e"] for r in runs])
    g = np.array([r.values["EscMracController.g[0]"] for r in runs])
    return runs, k, g


@pytest.mark.parametrize("method", ["random", "latin-hypercube"])
@pytest.mark.parametrize("sampler", [None, "escmrac-1"])
def test_the_default_sampler_draws_what_the_hand_written_one_drew(tmp_path, method, sampler):
    """Written out here as escmrac 0.1 drew them: per dimension in file order, from one
    default_rng(seed); an LHS dimension is (permutation + uniform) / n."""
    n, seed = 12, 5
    rng = np.random.default_rng(seed)
    u = []
    for _ in range(3):
        u.append((rng.permutation(n) + rng.random(n)) / n if method == "latin-hypercube" else rng.random(n))
    runs, k, g = points(spec(tmp_path, method, n, seed, sampler))
    assert np.array_equal(k, 1.0 + u[0] * 2.0)
    assert np.allclose(g, np.exp(np.log(1e6) + u[1] * (np.log(1e10) - np.log(1e6))), rtol=1e-15)
    assert [r.values["EscMracController.mimo"] for r in runs] == [bool(x < 0.5) for x in u[2]]


def test_qmc_latin_hypercube_is_scipys_stratified_and_seeded(tmp_path):
    runs, k, g = points(spec(tmp_path, "latin-hypercube", 16, 3, "qmc-1"))
    u = qmc.LatinHypercube(d=3, rng=np.random.default_rng(3)).random(16)
    assert np.array_equal(k, 1.0 + u[:, 0] * 2.0)
    assert sorted(np.floor((k - 1.0) / 2.0 * 16).astype(int)) == list(range(16))  # one per stratum
    assert sorted(np.floor((np.log10(g) - 6) / 4 * 16).astype(int)) == list(range(16))
    again = points(spec(tmp_path, "latin-hypercube", 16, 3, "qmc-1", "again.toml"))[1]
    other = points(spec(tmp_path, "latin-hypercube", 16, 4, "qmc-1", "other.toml"))[1]
    assert np.array_equal(again, k) and not np.array_equal(other, k)
    legacy = points(spec(tmp_path, "latin-hypercube", 16, 3, "escmrac-1", "legacy.toml"))[1]
    assert not np.array_equal(legacy, k)  # another version, other samples (and other run_ids)


def test_sobol_is_scrambled_seeded_and_balanced(tmp_path):
    runs, k, g = points(spec(tmp_path, "sobol", 32, 11, "qmc-1"))
    u = qmc.Sobol(d=3, scramble=True, rng=np.random.default_rng(11)).random_base2(5)
    assert np.array_equal(k, 1.0 + u[:, 0] * 2.0)
    # a (t, m, s)-net: each dimension alone has one point in each of the 32 equal intervals
    assert sorted(np.floor((k - 1.0) / 2.0 * 32).astype(int)) == list(range(32))
    assert sorted(np.floor((np.log10(g) - 6) / 4 * 32).astype(int)) == list(range(32))
    assert sum(r.values["EscMracController.mimo"] for r in runs) == 16  # choices balanced too
    other = points(spec(tmp_path, "sobol", 32, 12, "qmc-1", "other.toml"))[1]
    assert not np.array_equal(other, k)


def test_qmc_random_is_numpys_generator(tmp_path):
    k = points(spec(tmp_path, "random", 8, 2, "qmc-1"))[1]
    assert np.array_equal(k, 1.0 + np.random.default_rng(2).random((8, 3))[:, 0] * 2.0)


@pytest.mark.parametrize(
    "method, count, sampler, fragment",
    [
        ("sobol", 16, None, 'sobol needs sampler = "qmc-1"'),
        ("sobol", 12, "qmc-1", "powers of two"),
        ("random", 4, "qmc-2", "must be one of escmrac-1, qmc-1"),
        ("halton", 4, "qmc-1", "must be one of 'random', 'latin-hypercube', 'sobol'"),
        ("random", 0, None, "'count': must be an integer ≥ 1, got 0"),
        ("random", 2.5, None, "'count': must be an integer ≥ 1, got 2.5"),
    ],
)
def test_bad_sampler_settings_name_the_key(tmp_path, method, count, sampler, fragment):
    with pytest.raises(ValueError, match=r"\[sample\]") as info:
        spec(tmp_path, method, count, 1, sampler)
    assert fragment in str(info.value), str(info.value)


def test_one_point_is_a_sample_and_a_seed_is_a_whole_number_from_zero(tmp_path):
    # docs/sweep.md: count = 2^m for Sobol' (1, 2, 4, ...): one point is a power of two (2^0)
    assert len(spec(tmp_path, "sobol", 1, 0, "qmc-1").runs()) == 1
    assert len(spec(tmp_path, "random", 1, 0, name="one.toml").runs()) == 1
    with pytest.raises(ValueError, match=r"\[sample\] 'seed': must be an integer ≥ 0, got -1"):
        spec(tmp_path, "random", 2, -1, name="minus.toml")
