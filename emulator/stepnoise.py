"""`np.random.default_rng([seed, step]).integers(-1, 2, n)` without building a generator per step.

The sensor stream's contract is a ±1 noise drawn from a generator seeded with
`[seed, step]` (emulator.sensors). Building that generator (SeedSequence,
PCG64, Generator) costs more than the rest of a reply; `StepNoise` computes
the PCG64 state the SeedSequence would give, in plain Python, sets it on one
reused generator and draws from it, so the numbers are numpy's own. For
entropy words numpy's algorithm mixes differently (a seed or step of 2³² or
more, or a negative one, which numpy refuses) it builds the generator as
before.

numpy's SeedSequence (numpy/random/bit_generator.pyx, pool size 4):
`mix_entropy` hashes each entropy word into the pool with a hash constant that
advances by a fixed multiplier at every call, so the constants of the k-th
call are known in advance; then every pool word is mixed into every other;
`generate_state(4, uint64)` hashes the pool into eight 32-bit words, paired
low word first. PCG64 takes them as (initstate, initseq) and seeds as
pcg_setseq_128_srandom_r does.
"""

from __future__ import annotations

import numpy as np

_M32 = 0xFFFFFFFF
_M128 = (1 << 128) - 1
_INIT_A, _MULT_A, _INIT_B, _MULT_B = 0x43B0D7E5, 0x931E8875, 0x8B51F9DD, 0x58F38DED
_MIX_L, _MIX_R = 0xCA01F9DD, 0x4973F715
_PCG_MULT = (2549297995355413924 << 64) + 4865540595714422341


def _constants(init: int, mult: int, n: int) -> list[int]:
    out = [init]
    for _ in range(n):
        out.append((out[-1] * mult) & _M32)
    return out


#: mix_entropy's hash constants: call k xors with _A[k] and multiplies by _A[k + 1] (16 calls).
_A = _constants(_INIT_A, _MULT_A, 16)
#: generate_state's: word i xors with _B[i] and multiplies by _B[i + 1] (8 words).
_B = _constants(_INIT_B, _MULT_B, 8)


def _hashmix(value: int, k: int) -> int:
    value = ((value ^ _A[k]) * _A[k + 1]) & _M32
    return value ^ (value >> 16)


def _mix(x: int, y: int) -> int:
    r = (_MIX_L * x - _MIX_R * y) & _M32
    return r ^ (r >> 16)


class StepNoise:
    """Draws of `np.random.default_rng([seed, step]).integers(-1, 2, n)` for one seed and any step."""

    def __init__(self, seed: int) -> None:
        self.seed = seed
        self._fast = 0 <= seed <= _M32
        self._bits = np.random.PCG64(0)
        if self._fast:
            # The pool's words that do not depend on the step, after the first word's row of mixing.
            p0, p2, p3 = _hashmix(seed, 0), _hashmix(0, 2), _hashmix(0, 3)
            h0 = (_hashmix(p0, 4), _hashmix(p0, 5), _hashmix(p0, 6))
            self._pool = (p0, _mix(p2, h0[1]), _mix(p3, h0[2]))
            self._first = h0[0]

    def integers(self, step: int, n: int) -> list[int]:
        """n draws in -1..1, numpy's for the generator seeded with [seed, step].

        Generator.integers(-1, 2) takes 32-bit words (each 64-bit output low
        word first) by Lemire's method: u · 3 >> 32, rejecting a word whose
        u · 3 is 0 mod 2³², that is u = 0 (then the generator is built as before).
        """
        if self._fast and 0 <= step <= _M32:
            self._bits.state = {"bit_generator": "PCG64", "state": self._state(step), "has_uint32": 0,
                                "uinteger": 0}
            words = self._bits.random_raw((n + 1) // 2).view(np.uint32)[:n].tolist()
            if 0 not in words:
                return [(u * 3 >> 32) - 1 for u in words]
        return np.random.default_rng([self.seed, step]).integers(-1, 2, n).tolist()

    def _state(self, step: int) -> dict[str, int]:
        """PCG64's state after seeding from SeedSequence([seed, step]) (seed and step below 2³²)."""
        a, b, m32, mix_l, mix_r = _A, _B, _M32, _MIX_L, _MIX_R
        p0, p2, p3 = self._pool
        v = ((step ^ a[1]) * a[2]) & m32
        v = (mix_l * (v ^ (v >> 16)) - mix_r * self._first) & m32
        p1 = v ^ (v >> 16)
        # Rows 1, 2, 3 of mix_entropy: pool word s hashed (call k = 7..15) and mixed into each other word.
        h = ((p1 ^ a[7]) * a[8]) & m32
        r = (mix_l * p0 - mix_r * (h ^ (h >> 16))) & m32
        p0 = r ^ (r >> 16)
        h = ((p1 ^ a[8]) * a[9]) & m32
        r = (mix_l * p2 - mix_r * (h ^ (h >> 16))) & m32
        p2 = r ^ (r >> 16)
        h = ((p1 ^ a[9]) * a[10]) & m32
        r = (mix_l * p3 - mix_r * (h ^ (h >> 16))) & m32
        p3 = r ^ (r >> 16)
        h = ((p2 ^ a[10]) * a[11]) & m32
        r = (mix_l * p0 - mix_r * (h ^ (h >> 16))) & m32
        p0 = r ^ (r >> 16)
        h = ((p2 ^ a[11]) * a[12]) & m32
        r = (mix_l * p1 - mix_r * (h ^ (h >> 16))) & m32
        p1 = r ^ (r >> 16)
        h = ((p2 ^ a[12]) * a[13]) & m32
        r = (mix_l * p3 - mix_r * (h ^ (h >> 16))) & m32
        p3 = r ^ (r >> 16)
        h = ((p3 ^ a[13]) * a[14]) & m32
        r = (mix_l * p0 - mix_r * (h ^ (h >> 16))) & m32
        p0 = r ^ (r >> 16)
        h = ((p3 ^ a[14]) * a[15]) & m32
        r = (mix_l * p1 - mix_r * (h ^ (h >> 16))) & m32
        p1 = r ^ (r >> 16)
        h = ((p3 ^ a[15]) * a[16]) & m32
        r = (mix_l * p2 - mix_r * (h ^ (h >> 16))) & m32
        p2 = r ^ (r >> 16)
        # generate_state: the pool twice over, hashed into eight words.
        v = ((p0 ^ b[0]) * b[1]) & m32
        w0 = v ^ (v >> 16)
        v = ((p1 ^ b[1]) * b[2]) & m32
        w1 = v ^ (v >> 16)
        v = ((p2 ^ b[2]) * b[3]) & m32
        w2 = v ^ (v >> 16)
        v = ((p3 ^ b[3]) * b[4]) & m32
        w3 = v ^ (v >> 16)
        v = ((p0 ^ b[4]) * b[5]) & m32
        w4 = v ^ (v >> 16)
        v = ((p1 ^ b[5]) * b[6]) & m32
        w5 = v ^ (v >> 16)
        v = ((p2 ^ b[6]) * b[7]) & m32
        w6 = v ^ (v >> 16)
        v = ((p3 ^ b[7]) * b[8]) & m32
        w7 = v ^ (v >> 16)
        initstate = (w1 << 96) | (w0 << 64) | (w3 << 32) | w2
        initseq = (w5 << 96) | (w4 << 64) | (w7 << 32) | w6
        inc = ((initseq << 1) | 1) & _M128
        return {"state": (((inc + initstate) & _M128) * _PCG_MULT + inc) & _M128, "inc": inc}
