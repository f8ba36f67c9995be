"""The subject's stick: one axis of an SDL joystick (pygame), mapped per SPEC §5.

No joystick means a clear ``UsageError`` (exit 2): an experiment never silently falls back
to another input. A joystick unplugged mid-run ends the run as aborted ("joystick lost");
the next run opens the device afresh, so a re-plugged stick works again.
"""

from __future__ import annotations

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
        self.mapping = StickMapping.from_config(cfg)
        self._pump = pump
        self._lost = False
        self._joy = None
        self._open()

    def _open(self) -> None:
        pygame = init_pygame()
        self._pump.update_joysticks()  # lets SDL notice devices plugged in since the last look
        n = pygame.joystick.get_count()
        if self.index >= n:
            seen = ", ".join(f"{d['index']}: {d['name']}" for d in list_joysticks()) or "none"
            raise UsageError(
                f"--input joystick: no joystick {self.index} (looked for joystick index "
                f"{self.index}, axis {self.axis}; SDL sees {n}: {seen}); plug one in, check "
                f"`lrsim devices`, or choose --input keyboard/mouse/model"
            )
        joy = pygame.joystick.Joystick(self.index)
        if self.axis >= joy.get_numaxes():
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
            self.axis_value(), invert=self.invert, dead_zone=self.dead_zone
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
        }
