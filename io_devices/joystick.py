"""The subject's stick: one axis of an SDL joystick (pygame), mapped per SPEC §5.

No joystick means a clear ``UsageError`` (exit 2): an experiment never silently falls back
to another input. A joystick unplugged mid-run ends the run as aborted ("joystick lost");
the next run opens the device afresh, so a re-plugged stick works again.
"""

from __future__ import annotations

import math

import numpy as np

from io_devices.config import DeviceConfig
from io_devices.sdl import PUMP, EventPump, init_pygame
from plant.errors import UsageError
from plant.protocols import RunAborted
from plant.stick import StickMapping


def list_joysticks() -> list[dict]:
    """Every joystick SDL sees: index, name, GUID, axes, buttons, hats."""
    pygame = init_pygame()
    out = []
    for i in range(pygame.joystick.get_count()):
        j = pygame.joystick.Joystick(i)
        out.append(
            {
                "index": i,
                "name": j.get_name(),
                "guid": j.get_guid(),
                "instance_id": j.get_instance_id(),
                "axes": j.get_numaxes(),
                "buttons": j.get_numbuttons(),
                "hats": j.get_numhats(),
            }
        )
    return out


def calibrated(a: float, lo: float, centre: float, hi: float) -> float:
    """An axis reading on the calibrated scale: the rest ``centre`` reads 0 and each stop
    (``lo``, ``hi``) reads -1 / +1, each side scaled on its own (a stick whose springs
    centre it off the middle, or whose travel is not symmetric), clamped to [-1, 1]. The
    default calibration (-1, 0, 1) is the identity."""
    if not math.isfinite(a):
        return a
    x = (a - centre) / (hi - centre) if a >= centre else (a - centre) / (centre - lo)
    return max(-1.0, min(1.0, x))


class StickCalibrator:
    """The move-to-the-stops routine's arithmetic: fed the axis readings while the subject
    moves the stick to both stops and lets it go, ``result`` gives its stops (the extremes
    seen) and its rest (the median of the last ``rest_s``), or says what is missing."""

    def __init__(self, rest_s: float = 0.5, still: float = 0.03) -> None:
        self.rest_s, self.still = rest_s, still
        self.lo = math.inf
        self.hi = -math.inf
        self.samples: list[tuple[float, float]] = []

    def feed(self, t: float, a: float) -> None:
        if not math.isfinite(a):
            return
        self.lo, self.hi = min(self.lo, a), max(self.hi, a)
        self.samples.append((t, a))
        while self.samples and self.samples[0][0] < t - self.rest_s:
            self.samples.pop(0)

    def rest(self) -> list[float]:
        return [a for _, a in self.samples]

    def result(self) -> dict[str, float]:
        """{"axis_min", "axis_centre", "axis_max"}; a ``ValueError`` naming what is missing
        (a stop not reached, or the stick not resting) with the numbers."""
        from io_devices.config import MIN_HALF_TRAVEL

        rest = sorted(self.rest())
        if not rest:
            raise ValueError("no readings yet")
        centre = rest[len(rest) // 2]
        if rest[-1] - rest[0] > self.still:
            raise ValueError(f"let the stick go: it moved {rest[-1] - rest[0]:.3f} over the "
                             f"last {self.rest_s:g} s (at rest: <= {self.still:g})")
        for name, stop in (("left", self.lo), ("right", self.hi)):
            if abs(stop - centre) < MIN_HALF_TRAVEL:
                raise ValueError(f"move the stick to its {name} stop, then let it go: it "
                                 f"reached {stop:+.3f}, {abs(stop - centre):.3f} from its rest "
                                 f"{centre:+.3f} (needs >= {MIN_HALF_TRAVEL:g})")
        return {"axis_min": self.lo, "axis_centre": centre, "axis_max": self.hi}


class JoystickSource:
    """Input source: axis ``axis`` of joystick ``index`` -> stick deflection (rad)."""

    kind = "joystick"
    channels: tuple[str, ...] = ()

    def __init__(
        self,
        cfg: DeviceConfig,
        index: int | None = None,
        axis: int | None = None,
        invert: bool | None = None,
        dead_zone: float | None = None,
        pump: EventPump = PUMP,
    ) -> None:
        ic = cfg.input
        self.index = ic.joystick if index is None else index
        self.axis = ic.axis if axis is None else axis
        self.invert = ic.invert if invert is None else invert
        self.dead_zone = ic.dead_zone if dead_zone is None else dead_zone
        self.calibration = (ic.axis_min, ic.axis_centre, ic.axis_max)
        self.mapping = StickMapping.from_config(cfg)
        self._pump = pump
        self._lost = False
        self._joy = None
        self._open()

    def _open(self) -> None:
        pygame = init_pygame()
        self._pump.update_joysticks()  # lets SDL notice devices plugged in since the last look
        n = pygame.joystick.get_count()
        if not 0 <= self.index < n:
            seen = ", ".join(f"{d['index']}: {d['name']}" for d in list_joysticks()) or "none"
            raise UsageError(
                f"--input joystick: no joystick {self.index} (looked for joystick index "
                f"{self.index}, axis {self.axis}; SDL sees {n}: {seen}); plug one in, check "
                f"`lrsim devices`, or choose --input keyboard/mouse/model"
            )
        joy = pygame.joystick.Joystick(self.index)
        if not 0 <= self.axis < joy.get_numaxes():
            raise UsageError(
                f"--axis {self.axis}: joystick {self.index} ({joy.get_name()}) has "
                f"{joy.get_numaxes()} axes (0..{joy.get_numaxes() - 1})"
            )
        self._joy = joy
        self.name = joy.get_name()
        self.guid = joy.get_guid()
        self.instance_id = joy.get_instance_id()
        self._lost = False
        self._pump.add(self._on_events)

    def _on_events(self, events: list) -> None:
        import pygame

        for e in events:
            if e.type == pygame.JOYDEVICEREMOVED and e.instance_id == self.instance_id:
                self._lost = True

    def axis_value(self) -> float:
        """The axis reading in [-1, 1] as SDL saw it at the last event pump. pygame divides
        SDL's -32768..32767 by 32768, so full right would read 0.99997; rescaled by
        32768/32767 both ends reach full travel (left's -1.00003 is clamped)."""
        return max(-1.0, min(1.0, float(self._joy.get_axis(self.axis)) * (32768.0 / 32767.0)))

    def reset(self, seed: int) -> None:
        if self._lost or self._joy is None:
            self._open()

    def read(self, frame: np.ndarray) -> float:
        # SDL's joystick state updated right before reading, and the queue drained (the
        # listeners get every event, an unplug included): the axis is then microseconds old,
        # not the ~8 ms since the display's drain after the previous frame
        self._pump.update_joysticks()
        if self._lost:
            raise RunAborted("joystick lost")
        return self.mapping.axis_to_deflection(
            calibrated(self.axis_value(), *self.calibration), invert=self.invert,
            dead_zone=self.dead_zone,
        )

    def close(self) -> None:
        self._pump.remove(self._on_events)

    def describe(self) -> dict:
        return {
            "input": "joystick",
            "joystick": self.index,
            "name": getattr(self, "name", ""),
            "guid": getattr(self, "guid", ""),
            "axis": self.axis,
            "invert": self.invert,
            "dead_zone": self.dead_zone,
            "calibration": dict(zip(("axis_min", "axis_centre", "axis_max"),
                                    self.calibration)),
        }
