"""Reference model (5) and reference signals r(t) for the engraving task.

    ẋ*_t = A* x*_t + B* r                                                   (5)

The paper's A* (Sec. IV-A) has a static gain ≠ I, so x* would not settle on the desired path.
`ReferenceModel` therefore applies the prefilter r = M r_d, M = (−C A*^-1 B*)^-1, to its input
r_d by default (``prefilter=True``); with ``prefilter=False`` it is eq. (5) verbatim.
"""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

from ...controllers import presets
from .linear import ZohCache


class ReferenceModel:
    """Eq. (5), integrated exactly with r held over each step.

    Outputs after `step` are the state at the end of the step and the acceleration there
    (left limit with the held r): the values a sampled controller reads at the next tick.
    """

    def __init__(
        self,
        a_star=presets.A_STAR_PAPER,
        b_star=presets.B_STAR_PAPER,
        prefilter: bool = True,
        x0=(0.0, 0.0, 0.0, 0.0),
    ):
        self.a_star = np.array(a_star, float)
        self.b_star = np.array(b_star, float)
        self.m = presets.reference_prefilter(self.a_star, self.b_star) if prefilter else np.eye(2)
        self._b_m = self.b_star @ self.m
        self._zoh = ZohCache(self.a_star, self._b_m)
        self._acc_rows = self.a_star[[1, 3]]
        self._b_m_acc = self._b_m[[1, 3]]
        self.state = np.array(x0, float)
        self.r = np.zeros(2)  # r_d held on the current step

    def derivative(self, r=None) -> np.ndarray:
        """ẋ* of (5) at the current state for input r_d (default: the held one)."""
        r = self.r if r is None else np.asarray(r, float)
        return self.a_star @ self.state + self._b_m @ r

    def acceleration(self) -> np.ndarray:
        """[ẍ1*, ẍ2*]: rows 2 and 4 of (5) at the current state with the held r."""
        return self._acc_rows @ self.state + self._b_m_acc @ self.r

    def step(self, r, h: float) -> np.ndarray:
        phi, gamma = self._zoh(h)
        self.r = np.asarray(r, float)
        self.state = phi @ self.state + gamma @ self.r
        return self.state


def smoothstep(s: float) -> float:
    """Quintic 0→1 on s ∈ [0, 1], zero velocity and acceleration at both ends (C²)."""
    s = min(max(s, 0.0), 1.0)
    return s * s * s * (10.0 + s * (-15.0 + 6.0 * s))


class EngravingDemonstration:
    """Built-in demonstration: depth 0 → 2 mm → 3 mm → 1 mm and a 5 cm sweep, 20 s, C².

    Direction 1 (normal, depth, positive into the material) moves through the depth levels;
    direction 2 (parallel) sweeps 5 cm along the surface while the tool is in the material.
    Segments are (start [s], end [s], from [m], to [m]).
    """

    DEPTH = ((1.0, 3.0, 0.0, 2e-3), (7.0, 9.0, 2e-3, 3e-3), (11.0, 13.0, 3e-3, 1e-3))
    SWEEP = ((2.0, 14.0, 0.0, 5e-2),)
    DURATION = 20.0

    def __call__(self, t: float) -> np.ndarray:
        return np.array([_piecewise(self.DEPTH, t), _piecewise(self.SWEEP, t)])


def _piecewise(segments, t: float) -> float:
    value = segments[0][2]
    for t0, t1, y0, y1 in segments:
        if t >= t0:
            value = y0 + (y1 - y0) * smoothstep((t - t0) / (t1 - t0))
    return value


class CsvDemonstration:
    """A user demonstration: CSV with columns time [s], r1 [m], r2 [m]; linear interpolation.

    A header row is allowed. Before the first sample the first value is held, after the last
    the last. Raises ValueError naming the file and line for malformed content.
    """

    MAX_BYTES = 64 * 1024 * 1024

    def __init__(self, path):
        self.path = Path(path)
        self.time, self.values = load_demonstration_csv(self.path, self.MAX_BYTES)

    def __call__(self, t: float) -> np.ndarray:
        return np.array(
            [np.interp(t, self.time, self.values[:, 0]), np.interp(t, self.time, self.values[:, 1])]
        )


def load_demonstration_csv(path: Path, max_bytes: int):
    if not path.is_file():
        raise ValueError(f"{path}: demonstration file not found")
    if path.stat().st_size > max_bytes:
        raise ValueError(f"{path}: demonstration file larger than {max_bytes} bytes")
    rows = []
    with path.open(newline="") as f:
        for line_no, row in enumerate(csv.reader(f), start=1):
            if not row or all(not c.strip() for c in row):
                continue
            try:
                values = [float(c) for c in row]
            except ValueError:
                if not rows and line_no == 1:
                    continue  # header
                raise ValueError(f"{path}:{line_no}: not a number in {row!r}") from None
            if len(values) != 3:
                raise ValueError(f"{path}:{line_no}: expected 3 columns (time, r1, r2), got {len(values)}")
            if not all(np.isfinite(values)):
                raise ValueError(f"{path}:{line_no}: non-finite value")
            rows.append(values)
    if len(rows) < 2:
        raise ValueError(f"{path}: need at least two samples (time, r1, r2)")
    data = np.array(rows)
    if np.any(np.diff(data[:, 0]) <= 0):
        bad = int(np.argmax(np.diff(data[:, 0]) <= 0)) + 2
        raise ValueError(f"{path}: time must increase strictly (sample {bad})")
    return data[:, 0], data[:, 1:]
