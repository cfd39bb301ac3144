"""Visibility scores in 16 bits, so a grid cache file holds half the bytes of float32: a
logarithmic code, so the error is relative, as the ray caster's own is.
"""

from __future__ import annotations

import math

import numpy as np

from svp.models import VISIBILITY_UNIT_SR

#: Smallest nonzero score a code holds.
SCORE_MIN = 1e-4
#: Largest: the whole sphere.
SCORE_MAX = 4.0 * math.pi / VISIBILITY_UNIT_SR
#: Codes 1 .. CODE_MAX are nonzero scores.
CODE_MAX = np.iinfo(np.uint16).max
#: Natural log of the ratio between two consecutive codes (2.3e-4).
LOG_STEP = math.log(SCORE_MAX / SCORE_MIN) / (CODE_MAX - 1)
#: Bound on |decoded / score - 1| for scores from SCORE_MIN to SCORE_MAX (half a step, plus
#: float32 rounding of the decoded value). Rounding in log space errs by at most half a step:
#: 0.012 % of the score, a hundredth of the ray caster's worst error (1.4 % for a 0.15 m sign
#: at 10 m, docs/benchmarks.md).
MAX_RELATIVE_ERROR = math.expm1(LOG_STEP / 2.0) + 1e-6
#: Bound on |decoded - score| (in score units) below SCORE_MIN: such a score is coded as 0 or
#: SCORE_MIN, an error under 5e-5, a thousandth of the grids' floor (``MIN_SCORE`` = 0.05: no
#: threshold below it is accepted).
MAX_ABSOLUTE_ERROR_BELOW_MIN = SCORE_MIN / 2.0

#: Solid angle (sr, float32) of every code: decoding is one table lookup.
_DECODE_SR = np.concatenate(
    [
        np.zeros(1),
        VISIBILITY_UNIT_SR * SCORE_MIN * np.exp(np.arange(CODE_MAX, dtype=np.float64) * LOG_STEP),
    ]
).astype(np.float32)


def encode_sr(solid_angle_sr: np.ndarray) -> np.ndarray:
    """uint16 codes of solid angles (sr, any shape); 0 and negatives code as 0.

    Code 0 is exactly 0 (a hidden landmark stays hidden); code k >= 1 is the score
    ``SCORE_MIN * exp((k - 1) * LOG_STEP)``, from ``SCORE_MIN`` (1e-4) up to the whole sphere
    (4 pi sr, a score of about 413).
    """
    score = np.asarray(solid_angle_sr, dtype=np.float64) / VISIBILITY_UNIT_SR
    with np.errstate(divide="ignore", invalid="ignore"):
        k = np.rint(np.log(score / SCORE_MIN) / LOG_STEP) + 1.0
    codes = np.clip(np.nan_to_num(k, nan=1.0, neginf=1.0), 1, CODE_MAX).astype(np.uint16)
    codes[~(score >= SCORE_MIN / 2.0)] = 0
    return codes


def decode_sr(codes: np.ndarray) -> np.ndarray:
    """float32 solid angles (sr) of uint16 codes, same shape."""
    return _DECODE_SR[np.asarray(codes, dtype=np.uint16)]
