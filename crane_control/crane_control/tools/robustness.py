"""``scripts/robustness``: every law (or the ones named) over a grid or a Monte Carlo set
of plants, the law keeping its gains and nominal model as on the real testbed.

::

    scripts/robustness --law all --grid payload_mass=0.5:3.0:11 cable_length=0.4:1.2:9
    scripts/robustness --law apdsmc,lqr --samples 500 --seed 1 --range payload_mass=0.5:3
    scripts/robustness --grid friction_coulomb=3:6:4 --scheduler local

Writes ``DIR/robustness.csv`` (``law``, the varied parameters, the metrics of
``metrics.json``), ``DIR/summary.md`` (per law, the share of plants within the goals),
``DIR/heatmap-<law>-<metric>.png`` and ``DIR/heatmaps.png`` over the two first grid axes
(worst over any further axis), and a progress bar on a terminal. Exit status: 0 done, 2 bad
input (nothing written), 130 interrupted (the CSV holds the rows done so far).
"""

from __future__ import annotations

import argparse
import sys
import time

from crane_control.design import grid as gr
from crane_control.design import robustness as rb
from crane_control.design.dask_runner import runner
from crane_control.laws import LAWS
from crane_control.tools import design_cli as cli
from crane_control.tools.compare import parse_selection

PROG = "scripts/robustness"


def parse(argv):
    ap = argparse.ArgumentParser(prog=PROG, description=__doc__.split("\n\n")[0])
    ap.add_argument("--law", default="all", help="'all' or comma-separated laws")
    ap.add_argument("--grid", nargs="+", metavar="NAME=start:stop:count", help="grid axes")
    ap.add_argument("--samples", type=int, help="Monte Carlo: this many plants")
    ap.add_argument("--seed", type=int, default=0, help="Monte Carlo seed (0)")
    cli.add_plant_ranges(ap, "--range")
    ap.add_argument("--no-plots", action="store_true", help="skip the figures")
    cli.add_common(ap)
    return ap.parse_args(argv)


def plan(a):
    """(laws, varied names, axes or None, plants, settings, gains, out): all checked."""
    laws_text = ",".join(LAWS) if a.law == "all" else a.law
    laws, why = parse_selection(laws_text, list(LAWS), "law")
    if why:
        raise cli.InputError(why)
    settings = cli.check_settings(a)
    base = cli.nominal_case().plant
    if (a.grid is None) == (a.samples is None):
        raise cli.InputError("give either --grid NAME=start:stop:count ... or --samples N")
    try:
        if a.grid is not None:
            if a.range is not None:
                raise cli.InputError("--range goes with --samples, not --grid")
            axes = [gr.parse_axis(s) for s in a.grid]
            plants = gr.grid_plants(axes, base)
            varied = [ax.name for ax in axes]
        else:
            if a.seed < 0:
                raise cli.InputError(f"--seed must be >= 0, got {a.seed}")
            ranges = cli.plant_ranges(a.range, "--range")
            axes = None
            plants = gr.sample_plants(ranges, a.samples, a.seed, base)
            varied = list(ranges)
    except gr.SpecError as e:
        raise cli.InputError(str(e)) from None
    gains = cli.gains_of(a, laws)
    out = cli.check_out(a.out, "robustness")
    return laws, varied, axes, plants, settings, gains, out


def main(argv: list[str] | None = None) -> int:
    a = parse(argv)
    try:
        laws, varied, axes, plants, settings, gains, out = plan(a)
        run = runner(a.scheduler, a.workers)
    except (cli.InputError, ValueError) as e:
        return cli.fail(PROG, str(e))
    command = f"{PROG} " + " ".join(argv if argv is not None else sys.argv[1:])
    tasks = rb.chunks(laws, gains, cli.nominal_case().nominal, plants, settings)
    from tqdm import tqdm

    rows, csv_out, bar = [], None, None
    t0 = time.perf_counter()
    try:
        cli.make_out(out)
        csv_out = rb.CsvRows(out / "robustness.csv", varied)
        bar = tqdm(
            total=len(laws) * len(plants),
            unit="run",
            disable=True if a.quiet else None,
            desc=f"{len(laws)} laws x {len(plants)} plants ({run.description})",
        )
        rows = rb.run_study(tasks, csv_out, run.map, bar)
    except KeyboardInterrupt:
        done = 0 if csv_out is None else sum(1 for _ in open(out / "robustness.csv")) - 1
        print(
            f"\n{PROG}: interrupted; {out / 'robustness.csv'} holds the {done} rows done",
            file=sys.stderr,
        )
        return 130
    except cli.InputError as e:
        return cli.fail(PROG, str(e))
    finally:
        if bar is not None:
            bar.close()
        if csv_out is not None:
            csv_out.close()
        run.close()
    elapsed = time.perf_counter() - t0
    summary = rb.summary_markdown(rows, laws, command.strip())
    (out / "summary.md").write_text(summary)
    if not a.no_plots and axes is not None and len(axes) >= 2:
        rb.plot_heatmaps(rows, laws, axes, out, f"{len(plants)} plants, {settings.duration:g} s")
    print(summary)
    print(f"{len(rows)} runs of {settings.duration:g} s in {elapsed:.1f} s; wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
