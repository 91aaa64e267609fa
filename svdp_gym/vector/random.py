"""numpy's PCG64 and its ziggurat ``standard_normal`` as numba kernels on plain state arrays.

Why: the batched env draws the sensor noise of every env inside one numba call, from that
env's own generator, and must draw exactly the numbers ``Generator.standard_normal()`` would
(the single env calls it once per 1 ms period), so that N batched envs and N single envs with
the same seeds give the same episodes. A generator's state is four uint64 words
(``STATE_HI, STATE_LO, INC_HI, INC_LO``); :func:`load` and :func:`store` move it between a
``numpy.random.Generator`` (the reset-time draws, in Python) and a row of the batch's array.

The algorithm is numpy's (``numpy/random/src/pcg64``: the 128-bit LCG with its default
multiplier, XSL-RR output, the state stepped before the output; ``distributions.c``:
``random_standard_normal``), with the ziggurat tables numba ships for its own port.
"""
from __future__ import annotations

import numpy as np
from numba import njit
from numba.np.random._constants import fi_double, ki_double, wi_double, ziggurat_nor_inv_r, ziggurat_nor_r

STATE_HI, STATE_LO, INC_HI, INC_LO = range(4)
STATE_WORDS = 4

_MULTIPLIER = 0x2360ED051FC65DA44385DF649FCCF645  # PCG_DEFAULT_MULTIPLIER_128
_MULT_HI = np.uint64(_MULTIPLIER >> 64)
_MULT_LO = np.uint64(_MULTIPLIER & 0xFFFFFFFFFFFFFFFF)
_LOW32 = np.uint64(0xFFFFFFFF)
_LOW8 = np.uint64(0xFF)
_MANTISSA = np.uint64(0x000FFFFFFFFFFFFF)
_ONE = np.uint64(1)
_S1 = np.uint64(1)
_S8 = np.uint64(8)
_S11 = np.uint64(11)
_S32 = np.uint64(32)
_S58 = np.uint64(58)
_S63 = np.uint64(63)
_S64 = np.uint64(64)
_WORD = (1 << 64) - 1


@njit(cache=True)
def next_uint64(rng):
    """Step the 128-bit LCG in ``rng`` (one state row) and return its XSL-RR output."""
    hi = rng[STATE_HI]
    lo = rng[STATE_LO]
    a0 = lo & _LOW32
    a1 = lo >> _S32
    b0 = _MULT_LO & _LOW32
    b1 = _MULT_LO >> _S32
    p00 = a0 * b0
    p01 = a0 * b1
    p10 = a1 * b0
    p11 = a1 * b1
    mid = (p00 >> _S32) + (p01 & _LOW32) + (p10 & _LOW32)
    new_lo = (p00 & _LOW32) | (mid << _S32)
    new_hi = p11 + (p01 >> _S32) + (p10 >> _S32) + (mid >> _S32) + hi * _MULT_LO + lo * _MULT_HI
    lo2 = new_lo + rng[INC_LO]
    carry = _ONE if lo2 < new_lo else np.uint64(0)
    hi2 = new_hi + rng[INC_HI] + carry
    rng[STATE_HI] = hi2
    rng[STATE_LO] = lo2
    value = hi2 ^ lo2
    rotation = hi2 >> _S58
    return (value >> rotation) | (value << ((_S64 - rotation) & _S63))


@njit(cache=True)
def next_double(rng):
    """A uniform double in [0, 1), as numpy's ``next_double``."""
    return np.float64(next_uint64(rng) >> _S11) * (1.0 / 9007199254740992.0)


@njit(cache=True)
def standard_normal(rng):
    """One N(0, 1) draw, the same as ``Generator.standard_normal()`` on the same state."""
    while True:
        r = next_uint64(rng)
        idx = np.int64(r & _LOW8)
        r = r >> _S8
        sign = r & _S1
        rabs = (r >> _S1) & _MANTISSA
        x = np.float64(rabs) * wi_double[idx]
        if sign == _ONE:
            x = -x
        if rabs < ki_double[idx]:
            return x
        if idx == 0:
            while True:
                xx = -ziggurat_nor_inv_r * np.log1p(-next_double(rng))
                yy = -np.log1p(-next_double(rng))
                if yy + yy > xx * xx:
                    if ((rabs >> _S8) & _S1) == _ONE:
                        return -(ziggurat_nor_r + xx)
                    return ziggurat_nor_r + xx
        else:
            if (fi_double[idx - 1] - fi_double[idx]) * next_double(rng) + fi_double[idx] < np.exp(-0.5 * x * x):
                return x


def store(generator: np.random.Generator, row: np.ndarray) -> None:
    """Write ``generator``'s PCG64 state into ``row`` (four uint64 words)."""
    state = generator.bit_generator.state
    if state["bit_generator"] != "PCG64":
        raise TypeError(f"generator must use PCG64 (what gymnasium seeds), got {state['bit_generator']}")
    words = state["state"]
    row[STATE_HI] = words["state"] >> 64
    row[STATE_LO] = words["state"] & _WORD
    row[INC_HI] = words["inc"] >> 64
    row[INC_LO] = words["inc"] & _WORD


def load(row: np.ndarray, generator: np.random.Generator) -> None:
    """Put the state in ``row`` back into ``generator`` (its 32-bit buffer is kept)."""
    state = generator.bit_generator.state
    state["state"] = {"state": (int(row[STATE_HI]) << 64) | int(row[STATE_LO]),
                      "inc": (int(row[INC_HI]) << 64) | int(row[INC_LO])}
    generator.bit_generator.state = state
