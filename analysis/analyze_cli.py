"""`analyze results/`: the study's answer from the recorded (or simulated) sessions."""
from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from core.commands import CommandError, run

# the analysis (pandas, statsmodels) is loaded once the arguments are read: --help starts at once
from .wording import FORMATS, data_label, fmt


def main(argv: list[str] | None = None) -> int:
    return run(_main, argv, "the records are untouched and the report folder as it was; run it again")


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="analyze", description=__doc__)
    ap.add_argument("results", help="results folder (BIDS: sub-*/ses-*/*_task-gaitsearch_beh.tsv)")
    ap.add_argument("--out", help="report folder (default <results>/derivatives/analysis)")
    ap.add_argument("--exclude", nargs="*", default=[],
                    help="subjects or sessions to leave out: sub-03 or sub-03/ses-1")
    ap.add_argument("--rt-max", type=float, default=30.0, help="RTs above this (s) are outliers (default 30)")
    ap.add_argument("--rt-min", type=float, default=0.15, help="RTs below this (s) are outliers (default 0.15)")
    ap.add_argument("--outliers", choices=["mad", "sd", "none"], default="mad",
                    help="rule on log RT residuals from each subject x level median (mad, default) or mean (sd)")
    ap.add_argument("--outlier-k", type=float, default=3.0)
    ap.add_argument("--format", default=",".join(FORMATS), help=f"outputs, comma-separated from {','.join(FORMATS)}")
    ap.add_argument("--bootstrap", type=int, default=4000, help="bootstrap resamples (default 4000)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--level", choices=["nominal", "achieved"], default="nominal",
                    help="the x of the fit: the level each trial asked for (default), or the exaggeration its stimuli "
                         "achieved (the rows' achieved_m)")
    ap.add_argument("--include-simulated", action="store_true",
                    help="fit simulated sessions together with human ones (default: human only when both are present)")
    return ap


def _main(argv: list[str] | None) -> int:
    args = _parser().parse_args(argv)
    problems = _problems(args)
    if problems:
        print("error: " + "; ".join(problems), file=sys.stderr)
        return 2
    formats = [f.strip() for f in args.format.split(",") if f.strip()]
    bad = [f for f in formats if f not in FORMATS]
    if bad:
        print(f"error: unknown --format {', '.join(bad)}; choose from {', '.join(FORMATS)}", file=sys.stderr)
        return 2
    out = Path(args.out) if args.out else Path(args.results) / "derivatives" / "analysis"
    if Path(args.results).is_dir() and not _writable(out, args):
        return 2
    from .report import write_report
    from .study import analyze
    try:
        r = analyze(args.results, args.exclude, rt_max=args.rt_max, rt_min=args.rt_min, rule=args.outliers,
                    k=args.outlier_k, n_boot=args.bootstrap, seed=args.seed, include_simulated=args.include_simulated,
                    level=args.level)
    except (CommandError, FileNotFoundError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    for s in r.input.skipped:
        print(f"skipped {s['file']}: {s['reason']}", file=sys.stderr)
    try:
        written = write_report(r, out, formats)
    except OSError as err:
        where = f" ({err.filename})" if err.filename else ""
        print(f"error: cannot write the report to {out}: {err.strerror or err}{where}; the report folder is as it was "
              "(written whole or not at all)", file=sys.stderr)
        return 2
    _said(r, written)
    return 0


def _problems(args) -> list[str]:
    """What is wrong with the numbers given, each said."""
    import math
    problems = []
    if args.bootstrap < 10:
        problems.append(f"--bootstrap must be at least 10 resamples, got {args.bootstrap}")
    if not (math.isfinite(args.outlier_k) and args.outlier_k > 0):
        problems.append(f"--outlier-k must be a positive number, got {args.outlier_k}")
    if not (math.isfinite(args.rt_min) and math.isfinite(args.rt_max) and 0 <= args.rt_min < args.rt_max):
        problems.append(f"--rt-min and --rt-max must be numbers with 0 <= rt-min < rt-max, got {args.rt_min}, "
                        f"{args.rt_max}")
    return problems


def _writable(out: Path, args) -> bool:
    """Whether the report folder can be written (found before the computation, not after it: the report
    is written beside its folder, then put in place); said where not."""
    from .report import ReportFolderError, check_report_folder
    try:
        check_report_folder(out)
        out.parent.mkdir(parents=True, exist_ok=True)
        probe = out.parent / f".write-test-{os.getpid()}"
        probe.write_text("")
        probe.unlink()
        if out.exists():
            probe = out / f".write-test-{os.getpid()}"
            probe.write_text("")
            probe.unlink()
    except ReportFolderError as err:
        print(f"error: {err}", file=sys.stderr)
        return False
    except OSError as err:
        elsewhere = "give another --out" if args.out else "pass --out to put it elsewhere"
        print(f"error: cannot write the report to {out}: {err.strerror or err}; {elsewhere}", file=sys.stderr)
        return False
    return True


def _said(r, written: list[Path]) -> None:
    """The answer in a line or two, and where the report is."""
    q, b = r.quartic, r.bootstrap
    label = data_label(r)
    if label:
        print(label)
    for note in r.input.notes:
        if "simulated sessions" in note or "where they were recorded" in note:
            print(note)
    head = f"{r.sessions} sessions, {len(r.subjects)} subjects: "
    if q.saturated:
        print(head + f"no answer: the degree-{q.degree} polynomial interpolates the {q.n_levels} level means "
                     "(no residual degrees of freedom, no test)")
    elif r.answer["best_m"] is None:
        print(head + f"no evidence that RT depends on m (p = {r.effect['p']:.3f}): no best m" if r.effect.get("p")
              is not None else head + f"no test of an m effect: no best m ({r.effect.get('note')})")
    else:
        d = r.answer["digits"]
        edge = " (the set reaches an end of the range: the minimum may lie at or beyond it)" \
            if r.answer["reaches_low"] or r.answer["reaches_high"] else ""
        print(head + f"lowest RT at m = {fmt(q.best_m, d)} (confidence set {fmt(b['ci_low'], d)} to "
                     f"{fmt(b['ci_high'], d)}){edge}; paper: {r.paper_best_m}")
    print(f"wrote {', '.join(str(p) for p in written)}")




if __name__ == "__main__":
    sys.exit(main())
