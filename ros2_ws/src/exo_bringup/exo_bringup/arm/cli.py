# SPDX-License-Identifier: Apache-2.0
"""``arm`` subcommand: the ch. 3.5 scenarios and the region-radius calculator.

Usage::

    arm --scenario sim3d|test1|test2|test3 [--json] [--out DIR] [--no-figure]
        [--max-modifier-inverse-gain G]
    arm regions --k1 K --a A --a-h AH --p P [--json]

``regions`` prints ``a_i_m`` and ``a_r_m`` from eq. 3.17 (distances in m, ``a`` in 1/m^2, ``k1``
and ``p`` in the same force-per-length unit).
"""

from __future__ import annotations

import json
import pathlib
import sys
from collections.abc import Sequence

from exo_bringup.cliutil import ArgumentParser, float_in
from exo_bringup.paths import bags_dir
from exo_low_level.arm.regions import region_radii


def _regions(argv: Sequence[str]) -> int:
    parser = ArgumentParser(prog='arm regions',
                                     description='a_i and a_r from eq. 3.17 (thesis ch. 3.3.1)')
    finite = float_in(-1e12, 1e12)  # finite; the ranges are checked by region_radii
    parser.add_argument('--k1', type=finite, required=True, help='stiffness scale k_1 (N/m)')
    parser.add_argument('--a', type=finite, required=True, help='stiffness width a (1/m^2)')
    parser.add_argument('--a-h', type=finite, required=True,
                        help='human-region radius a_h (m)')
    parser.add_argument('--p', type=finite, required=True,
                        help='quantization step p (same unit as k1)')
    parser.add_argument('--json', action='store_true', help='print JSON')
    args = parser.parse_args(list(argv))
    try:
        a_i, a_r = region_radii(args.k1, args.a, args.a_h, args.p)
        if not args.a_h < a_r:
            raise ValueError(f'a_h={args.a_h!r} is not below a_r={a_r!r}')
    except ValueError as exc:
        print(f'error: {exc}', file=sys.stderr)
        return 2
    if args.json:
        print(json.dumps({'a_i_m': a_i, 'a_r_m': a_r, 'k1': args.k1, 'a_per_m2': args.a,
                          'a_h_m': args.a_h, 'p': args.p}))
    else:
        print(f'a_i_m = {a_i:.6g}\na_r_m = {a_r:.6g}')
    return 0


def _fmt(value: object) -> str:
    if value is None:
        return 'n/a'
    if isinstance(value, float):
        return f'{value:.4g}'
    return str(value)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; returns the exit code (0 ok, 2 bad input)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv and argv[0] == 'regions':
        return _regions(argv[1:])
    parser = ArgumentParser(prog='arm', description='rehabilitation-arm scenarios '
                                     '(thesis ch. 3.5); "arm regions -h" for the radii')
    parser.add_argument('--scenario', required=True,
                        choices=('sim3d', 'test1', 'test2', 'test3'))
    parser.add_argument('--json', action='store_true', help='print the metrics as JSON')
    parser.add_argument('--out', type=pathlib.Path, default=bags_dir('arm'),
                        help='directory for the figure and metrics (default bags/arm)')
    parser.add_argument('--no-figure', action='store_true', help='skip the figure')
    parser.add_argument('--max-modifier-inverse-gain', type=float_in(0.0, 1e9, lo_open=True),
                        default=None,
                        help='saturation of the modifier inverse (default: controller default)')
    args = parser.parse_args(argv)

    from exo_bringup.arm import scenarios
    try:
        _, log, metrics = scenarios.run(args.scenario, progress=not args.json,
                                        max_modifier_inverse_gain=args.max_modifier_inverse_gain)
    except ValueError as exc:
        print(f'error: {exc}', file=sys.stderr)
        return 2
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / f'arm_{args.scenario}.json').write_text(json.dumps(metrics, indent=2))
    if not args.no_figure:
        from exo_bringup.arm.figures import plot_scenario
        metrics['figure'] = str(plot_scenario(args.scenario, log, metrics, args.out))
    if args.json:
        print(json.dumps(metrics))
        return 0
    thesis = metrics['thesis']
    print(f'scenario {args.scenario}  (a_h={metrics["a_h_m"]:.4g} m, a_i={metrics["a_i_m"]:.4g}'
          f' m, a_r={metrics["a_r_m"]:.4g} m, a_t={metrics["a_t_m"]:.4g} m)')
    print(f'{"quantity":<30}{"simulated":>14}{"thesis":>14}')
    for key in ('region_at_start', 'region_at_end', 't_enter_rdr_s', 't_enter_hdr_s',
                'settled_from_s', 'e_r_rms_m', 'e_r_rms_from_thesis_settle_m', 'e_v_rms_m_s',
                'a_i_m', 'a_r_m'):
        if key == 'e_r_rms_from_thesis_settle_m':
            if metrics[key] is None:
                continue
            ref = thesis.get('e_r_rms_m')
        else:
            ref = thesis.get(key)
        print(f'{key:<30}{_fmt(metrics[key]):>14}{_fmt(ref):>14}')
    print(f'max |tau| = {metrics["max_abs_torque_nm"]:.4g} N m, saturated '
          f'{100.0 * metrics["torque_saturated_fraction"]:.2f} % of samples')
    if 'figure' in metrics:
        print(f'figure: {metrics["figure"]}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
