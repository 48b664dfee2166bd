"""The reference signals r(t) against hand-computed values (fmus/models/reference.py docstrings).

EngravingDemonstration: "depth 0 → 2 mm → 3 mm → 1 mm and a 5 cm sweep, 20 s, C²", segments
depth 1–3 s: 0 → 2 mm, 7–9 s: 2 → 3 mm, 11–13 s: 3 → 1 mm; sweep 2–14 s: 0 → 5 cm; quintic
smoothstep s³(10 − 15 s + 6 s²) inside each segment. CsvDemonstration: linear interpolation,
first value held before the first sample and last value after the last.
"""

from __future__ import annotations

import pytest

from escmrac.fmus.models.reference import CsvDemonstration, EngravingDemonstration

# smoothstep at s = 1/4, 1/2, 3/4, by hand: (1/64)(10 − 15/4 + 6/16) = 0.103515625; 1/2; 1 − 0.103515625
S_QUARTER, S_HALF, S_THREE_QUARTERS = 0.103515625, 0.5, 0.896484375

HAND = [  # t [s], r1 [m], r2 [m]
    (0.0, 0.0, 0.0),
    (1.0, 0.0, 0.0),
    (1.5, 2e-3 * S_QUARTER, 0.0),
    (2.0, 1e-3, 0.0),
    (3.0, 2e-3, 5e-2 * (1 / 12) ** 3 * (10 - 15 / 12 + 6 / 144)),
    (5.0, 2e-3, 5e-2 * (1 / 4) ** 3 * (10 - 15 / 4 + 6 / 16)),
    (7.5, 2e-3 + 1e-3 * S_QUARTER, 5e-2 * (5.5 / 12) ** 3 * (10 - 15 * 5.5 / 12 + 6 * (5.5 / 12) ** 2)),
    (8.0, 2.5e-3, 2.5e-2),
    (9.0, 3e-3, 5e-2 * (7 / 12) ** 3 * (10 - 15 * 7 / 12 + 6 * (7 / 12) ** 2)),
    (10.0, 3e-3, 5e-2 * (8 / 12) ** 3 * (10 - 15 * 8 / 12 + 6 * (8 / 12) ** 2)),  # the 3 mm plateau
    (12.0, 2e-3, 5e-2 * (10 / 12) ** 3 * (10 - 15 * 10 / 12 + 6 * (10 / 12) ** 2)),
    (
        12.5,
        3e-3 - 2e-3 * S_THREE_QUARTERS,
        5e-2 * (10.5 / 12) ** 3 * (10 - 15 * 10.5 / 12 + 6 * (10.5 / 12) ** 2),
    ),
    (14.0, 1e-3, 5e-2),
    (20.0, 1e-3, 5e-2),
    (25.0, 1e-3, 5e-2),
]


@pytest.mark.parametrize("t,r1,r2", HAND)
def test_engraving_demonstration_has_its_documented_shape(t, r1, r2):
    assert EngravingDemonstration()(t) == pytest.approx([r1, r2], rel=1e-12, abs=1e-18)


def test_engraving_demonstration_is_c2_at_the_segment_joints():
    sig = EngravingDemonstration()
    dt = 1e-4
    for t, i in [(1.0, 0), (3.0, 0), (7.0, 0), (9.0, 0), (11.0, 0), (13.0, 0), (2.0, 1), (14.0, 1)]:
        r_m, r_0, r_p = sig(t - dt)[i], sig(t)[i], sig(t + dt)[i]
        velocity = (r_p - r_m) / (2 * dt)
        acceleration = (r_p - 2 * r_0 + r_m) / dt**2
        # a quintic that starts with zero velocity and acceleration: |v| ~ 30 Δ s², |a| ~ 60 Δ s / T²
        assert abs(velocity) <= 1e-8, (t, i, velocity)
        assert abs(acceleration) <= 1e-4, (t, i, acceleration)
    assert sig.DURATION == 20.0


def test_csv_demonstration_interpolates_linearly_and_holds_the_ends(tmp_path):
    csv = tmp_path / "demo.csv"
    csv.write_text(
        "time,r1,r2\n1.0,0.0,0.004\n\n2.0,0.002,0.0\n , , \n4.0,-0.002,0.001\n"
    )  # blank rows skipped
    sig = CsvDemonstration(csv)
    for t, r1, r2 in [
        (0.0, 0.0, 0.004),
        (1.0, 0.0, 0.004),
        (1.25, 0.0005, 0.003),
        (1.5, 0.001, 0.002),
        (2.0, 0.002, 0.0),
        (3.0, 0.0, 0.0005),
        (3.5, -0.001, 0.00075),
        (4.0, -0.002, 0.001),
        (9.0, -0.002, 0.001),
    ]:
        assert sig(t) == pytest.approx([r1, r2], rel=1e-12, abs=1e-18), t


@pytest.mark.parametrize(
    "text,problem",
    [
        ("time,r1,r2\n0,0,0\n", "at least two samples"),
        ("0,0,0\n1,0\n", ":2: expected 3 columns"),
        ("0,0,0\n0,1,1\n", "increase strictly (sample 2)"),
        ("0,0,0\n1,5,5\n2,1,1\n2,3,3\n", "increase strictly (sample 4)"),
        ("\ntime,r1,r2\n0,0,0\n1,1,1\n", ":2: not a number"),  # a header only as the first line
        ("0,0,0\n1,x,0\n", ":2: not a number"),
        ("0,0,0\n1,nan,0\n", ":2: non-finite"),
    ],
)
def test_csv_demonstration_names_file_line_and_problem(tmp_path, text, problem):
    csv = tmp_path / "bad.csv"
    csv.write_text(text)
    with pytest.raises(ValueError, match="bad.csv") as err:
        CsvDemonstration(csv)
    assert problem in str(err.value)


def test_csv_demonstration_size_limit(tmp_path):
    # a realistic demonstration (20 s at 1 kHz, ~0.5 MB) loads; the limit refuses only files above it
    big = tmp_path / "long.csv"
    big.write_text(
        "time,r1,r2\n"
        + "".join(f"{k * 1e-3:.3f},{1e-3 * (k % 7):.6f},{2e-4 * k:.6f}\n" for k in range(20001))
    )
    assert big.stat().st_size > 400_000
    assert CsvDemonstration(big)(10.0) == pytest.approx([1e-3 * (10000 % 7), 2.0], rel=1e-12)

    class Small(CsvDemonstration):
        MAX_BYTES = 32

    exact = tmp_path / "exact.csv"
    exact.write_text("0,0,0\n1,0.001,0.002\n2,0,0.00001\n")  # exactly 32 bytes: accepted
    assert exact.stat().st_size == 32
    Small(exact)
    exact.write_text(exact.read_text() + "\n")  # 33 bytes (a blank line)
    with pytest.raises(ValueError, match="larger than 32 bytes"):
        Small(exact)
