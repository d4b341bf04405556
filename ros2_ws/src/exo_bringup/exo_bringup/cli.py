# SPDX-License-Identifier: Apache-2.0
"""The ``./exo`` subcommands that run Python: one entry, one exit code per subcommand."""

from __future__ import annotations

import sys
from collections.abc import Callable

from exo_bringup.cliutil import run


def _demo(argv: list[str]) -> int:
    from exo_bringup import demo
    return demo.main(argv)


def _sim(argv: list[str]) -> int:
    from exo_bringup import sim
    return sim.main(argv)


def _analyze(argv: list[str]) -> int:
    from exo_bringup import analyze_cli
    return analyze_cli.main(argv)


def _replay(argv: list[str]) -> int:
    from exo_bringup import replay
    return replay.main(argv)


def _faults(argv: list[str]) -> int:
    from exo_bringup import faults
    return faults.main(argv)


def _profile(argv: list[str]) -> int:
    from exo_high_level import cli
    return cli.main(argv)


def _metabolic(argv: list[str]) -> int:
    from exo_metabolic import cli
    return cli.main(argv)


def _hilo(argv: list[str]) -> int:
    from exo_metabolic import cli
    return cli.main(['hilo', *argv])


def _tune(argv: list[str]) -> int:
    from exo_bringup import tune
    return tune.main(argv)


def _design(argv: list[str]) -> int:
    from exo_bringup.design import cli
    return cli.main(['design', *argv])


def _energy_shaping(argv: list[str]) -> int:
    from exo_bringup.design import cli
    return cli.main(['energy-shaping', *argv])


def _leg(argv: list[str]) -> int:
    from exo_bringup import leg_cli
    return leg_cli.main(argv)


def _plant(argv: list[str]) -> int:
    from exo_plant_sim import cli
    return cli.main(argv)


def _arm(argv: list[str]) -> int:
    from exo_bringup.arm import cli
    return cli.main(argv)


def _experiment(argv: list[str]) -> int:
    from exo_bringup.experiments import cli
    return cli.main(argv)


SUBCOMMANDS: dict[str, tuple[Callable[[list[str]], int], str]] = {
    'demo': (_demo, 'plant + H1 + PD* + recorder in lockstep: bag, summary.json, figure'),
    'sim': (_sim, 'closed loop offline (pure cores) or through the ROS graph (--graph)'),
    'analyze': (_analyze, 'stride metrics and figure from a recorded bag'),
    'replay': (_replay, 'republish a recorded bag on its topics'),
    'faults': (_faults, 'fault campaign on the real-time graph (issue 13): limits, reactions'),
    'plant': (_plant, 'plant tools: passive-walk calibration (motor fixed, thesis ch. 5.2.5)'),
    'profile': (_profile, 'evaluate / plot the high-level torque generators'),
    'metabolic': (_metabolic, 'metabolic estimate from a breath file (Brockway + inversion)'),
    'tune': (_tune, 'ch. 4.2.5 gain tuning (raise K_p to oscillation, Ziegler-Nichols)'),
    'experiment': (_experiment, 'thesis experiments: torque-grid, ilc-gain, stiffness'),
    'arm': (_arm, 'rehabilitation arm scenarios (thesis ch. 3) and region radii'),
    'design': (_design, 'admittance shaping design tool (seed 003)'),
    'energy-shaping': (_energy_shaping, 'energy shaping torques along kinematics (seed 001)'),
    'leg': (_leg, 'knee-ankle (energy shaping) or hip (admittance) leg, offline or graph'),
    'hilo': (_hilo, 'human-in-the-loop optimization on the simulated subject'),
}


def usage() -> str:
    lines = ['usage: ./exo SUBCOMMAND [ARGS...]', '']
    lines += [f'  {name:<10} {text}' for name, (_, text) in SUBCOMMANDS.items()]
    return '\n'.join(lines)


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if not argv or argv[0] not in SUBCOMMANDS:
        what = f"unknown subcommand '{argv[0]}'" if argv else 'missing subcommand'
        print(f'exo: {what}\n{usage()}', file=sys.stderr)
        return 2
    func, _ = SUBCOMMANDS[argv[0]]
    # one convention for every subcommand (exo_safety.cli): a bad input that escaped the
    # subcommand's own checks is one line and exit 2, an unexpected error one line and exit 1
    return run(f'exo {argv[0]}', lambda: func(argv[1:]))


if __name__ == '__main__':
    sys.exit(main())
