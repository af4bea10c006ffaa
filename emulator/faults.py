"""Fault injection: what goes wrong on the cable and in the servos, and when.

A `FaultSpec` comes from command-line flags or from the `[faults]` table of a
course file (flags win). `FaultInjector` draws from seeded generators, one per
kind of fault, so adding one fault does not change when another fires.

- corrupt_rate: each byte crossing the cable (either direction) is replaced by
  a different random byte with this probability;
- drop_rate: each sensor request goes unanswered with this probability;
- late_rate, late_ms: each reply is held back late_ms with this probability;
- stuck_servo NAME[@SECONDS]: from that simulated time on (default 0) the
  servo stops following its commands and holds its angle;
- disconnect_at SECONDS: at that simulated time the board closes its pty and
  removes the link, as if the USB-serial adapter were pulled.

In lockstep, lateness is simulated time, not a wait: the board holds nothing
back but sends a lockstep notice at once (``lockstep_notice``) — the reply is
late by so many ms, or will not come — and the host judges it against its own
timeout, so a late or dropped reply is decided the same on a quiet and on a
loaded machine. In realtime the reply is really held back (or never sent).
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Any

import numpy as np

from emulator.errors import EmulatorError
from emulator.joints import MOTOR_NAMES


#: First bytes of every lockstep notice. A notice is 33 ASCII bytes ending in a newline, the length of
#: a reply, which always ends in 0x00: a notice is never taken for a reply.
NOTICE_PREFIX = b"#lockstep "
NOTICE_LEN = 33


def lockstep_notice(late_s: float | None) -> bytes:
    """The lockstep notice for a reply ``late_s`` seconds late, or (None) for one that will not come.

    ``#lockstep late   300.0 ms`` or ``#lockstep no reply``, padded with spaces to 32 bytes, then a newline.
    """
    text = "no reply" if late_s is None else f"late {late_s * 1000:7.1f} ms"
    return (NOTICE_PREFIX + text.encode("ascii")).ljust(NOTICE_LEN - 1) + b"\n"


class FaultError(EmulatorError):
    """A fault specification that cannot be used."""


@dataclass(frozen=True)
class StuckServo:
    """Servo `motor` (a MOTOR_NAMES entry) sticks at simulated time `at_s`."""

    motor: str
    at_s: float = 0.0

    @property
    def index(self) -> int:
        return MOTOR_NAMES.index(self.motor)


@dataclass(frozen=True)
class FaultSpec:
    """Which faults to inject; the defaults inject none."""

    corrupt_rate: float = 0.0
    drop_rate: float = 0.0
    late_rate: float = 0.0
    late_ms: float = 50.0
    stuck_servo: tuple[StuckServo, ...] = ()
    disconnect_at: float | None = None

    def __post_init__(self) -> None:
        for name in ("corrupt_rate", "drop_rate", "late_rate"):
            value = getattr(self, name)
            if not 0.0 <= value <= 1.0:
                raise FaultError(f"{name} must be a probability in [0, 1], got {value}")
        if not 0.0 <= self.late_ms <= 10_000.0:
            raise FaultError(f"late_ms must be in [0, 10000] ms, got {self.late_ms}")
        if self.disconnect_at is not None and not self.disconnect_at >= 0.0:
            raise FaultError(f"disconnect_at must be a time ≥ 0 s, got {self.disconnect_at}")


def parse_stuck_servo(text: str) -> StuckServo:
    """Parse NAME[@SECONDS], e.g. "FR1" or "CL2@3.5"."""
    name, _, at = text.strip().partition("@")
    name = name.strip().upper()
    if name not in MOTOR_NAMES:
        raise FaultError(f"stuck servo {text!r}: unknown servo {name!r}; use one of {' '.join(MOTOR_NAMES)}")
    try:
        at_s = float(at) if at else 0.0
    except ValueError:
        raise FaultError(f"stuck servo {text!r}: {at!r} is not a time in seconds (NAME@SECONDS)") from None
    if not at_s >= 0.0 or at_s == float("inf"):
        raise FaultError(f"stuck servo {text!r}: the time must be a finite number of seconds ≥ 0")
    return StuckServo(name, at_s)


def spec_from_table(table: Any, source: str = "[faults]") -> FaultSpec:
    """A FaultSpec from a course file's `[faults]` table (keys as the FaultSpec fields)."""
    if not isinstance(table, dict):
        raise FaultError(f"{source} must be a table")
    known = {f.name for f in fields(FaultSpec)}
    unknown = sorted(set(table) - known)
    if unknown:
        raise FaultError(f"{source}: unknown key(s) {', '.join(unknown)}; known: {', '.join(sorted(known))}")
    values: dict[str, Any] = {}
    for key, value in table.items():
        if key == "stuck_servo":
            items = [value] if isinstance(value, str) else value
            if not isinstance(items, list) or not all(isinstance(v, str) for v in items):
                raise FaultError(f"{source}: stuck_servo must be a string or a list of strings like \"FR1@2.0\"")
            values[key] = tuple(parse_stuck_servo(v) for v in items)
        elif isinstance(value, bool) or not isinstance(value, (int, float)):
            raise FaultError(f"{source}: {key} must be a number, got {value!r}")
        else:
            values[key] = float(value)
    return FaultSpec(**values)


def merge(base: FaultSpec, **overrides: Any) -> FaultSpec:
    """`base` with the overrides that are not None (flags over course file)."""
    given = {k: v for k, v in overrides.items() if v is not None}
    unknown = set(given) - {f.name for f in fields(FaultSpec)}
    if unknown:
        raise FaultError(f"unknown fault(s): {', '.join(sorted(unknown))}")
    current = {f.name: getattr(base, f.name) for f in fields(FaultSpec)}
    return FaultSpec(**(current | given))


class FaultInjector:
    """Decides, step by step, which faults fire. Deterministic for a seed."""

    def __init__(self, spec: FaultSpec, seed: int = 0) -> None:
        self.spec = spec
        self._corrupt_rng, self._drop_rng, self._late_rng = (
            np.random.default_rng([seed, kind]) for kind in (1, 2, 3)
        )
        self._stuck_pending = sorted(spec.stuck_servo, key=lambda s: s.at_s)

    def corrupt(self, data: bytes) -> bytes:
        """`data` with each byte replaced by a different random byte at corrupt_rate."""
        if self.spec.corrupt_rate == 0.0 or not data:
            return data
        raw = np.frombuffer(data, dtype=np.uint8).copy()
        hit = self._corrupt_rng.random(raw.size) < self.spec.corrupt_rate
        if hit.any():
            shift = self._corrupt_rng.integers(1, 256, int(hit.sum()), dtype=np.int64)
            raw[hit] = ((raw[hit].astype(np.int64) + shift) % 256).astype(np.uint8)
        return raw.tobytes()

    def drop_reply(self) -> bool:
        """Whether to leave this sensor request unanswered."""
        return self.spec.drop_rate > 0.0 and bool(self._drop_rng.random() < self.spec.drop_rate)

    def reply_delay_s(self) -> float:
        """Extra seconds to hold this reply back (0 unless it is late)."""
        if self.spec.late_rate > 0.0 and self._late_rng.random() < self.spec.late_rate:
            return self.spec.late_ms / 1000.0
        return 0.0

    def servos_to_stick(self, t_s: float) -> list[StuckServo]:
        """The servos whose sticking time has come by simulated time t_s (each once)."""
        due = [s for s in self._stuck_pending if s.at_s <= t_s]
        self._stuck_pending = self._stuck_pending[len(due):]
        return due

    def disconnect_due(self, t_s: float) -> bool:
        """Whether the board should vanish at simulated time t_s."""
        return self.spec.disconnect_at is not None and t_s >= self.spec.disconnect_at
