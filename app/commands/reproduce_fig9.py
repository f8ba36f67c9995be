"""``lrsim reproduce fig9``: the Fig. 8 study with remnant (Eq. 20): 20 runs per model
(seeds 0..19), each run's ARX estimate thin, their mean thick, against Eq. 19. The orders
are Fig. 8's (each model's, by the plateau rule on its noise-free run) unless --na/--nb."""

from __future__ import annotations

import argparse

from app.commands import reproduce_fig8 as fig8

HELP = "Fig. 9: ARX Y_ft+ey of the four models with remnant, 20 runs each, vs Eq. 19"


def add_arguments(p: argparse.ArgumentParser) -> None:
    fig8.add_arguments(p, runs_default=20)


TITLE = "Fig. 9: ARX estimates of Y_ft+ey with remnant (thin: runs, thick: mean) vs Eq. 19"


def main(args: argparse.Namespace, orders: dict | None = None) -> int:
    return fig8.run(args, True, "fig9", TITLE, orders)
