"""`run_session`: one participant's session of the gait search task.

    run_session --subject 03 [--session 1] [--protocol protocols/paper.toml] [--stimuli DIR]
                [--results DIR] [--windowed | --fullscreen | --offscreen] [--screen N]
                [--resume] [--force] [--autopilot | --replay FILE] [--speed N] [--allow-shrink]
                [--screenshots DIR]
"""
from __future__ import annotations

import argparse
import shlex
import sys
from dataclasses import dataclass
from pathlib import Path

import core.commands
from core.atomic import write_json
from core.commands import CommandError, cannot_write, handle_signals, interrupted, report
from core.provenance import stamp
from observers import OBSERVERS, PREDICTS, ModelParticipant, load_params
from stimuli import load, load_protocol

from .dataset import check_before_start
from .design import level_chooser, session_seed
from .record_errors import RecordError
from .records import (
    SessionComplete,
    StartMode,
    TrialLog,
    end_session,
    finished_trials,
    recorded_levels,
    run_entry,
    start_session,
    validate_label,
)
from .script import load_schedule


def stimulus_set_for(protocol, path: str | None):
    """The given set, or the protocol's default set (built first if it is missing or out of date)."""
    if path:
        stim = load(path)
        stim.check_protocol(protocol)
        return stim
    # only here the synthesis is loaded: a session on a built set starts without it
    from core.jobs import jobs_for
    from stimuli.build import build_set, default_set_path, walks_from_dataset
    walks = walks_from_dataset(protocol.stimuli.dataset, protocol)
    out = default_set_path(protocol, walks.label)
    stim, status = build_set(protocol, walks, out, progress=True, n_jobs=jobs_for(len(walks.inputs), None),
                             cache=True)
    if status != "up to date":
        print(f"built the stimulus set {out}" + (" (from the cache)" if status == "built from the cache" else ""))
    return stim


def parse(argv):
    ap = argparse.ArgumentParser(
        prog="run_session", description="Run one session of the gait search task (experiment/task.py), full screen "
        "unless --windowed or --offscreen.", formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="keys at the display:\n"
               "  SPACE      go on from a text screen (instructions, practice over, break)\n"
               "  Escape     ask whether to quit; then Y quits (every finished trial is saved) and N goes on\n"
               "             (a trial interrupted before its answer is shown again, and its row counts that)\n"
               "an aborted, killed or crashed session continues with the same command and --resume.\n"
               "without --stimuli the protocol's own set is used, built first if needed; the first line printed\n"
               "names it and whether its walkers are motion capture or the built-in synthetic ones.")
    ap.add_argument("--subject", required=True, help="participant label, letters and digits (BIDS)")
    ap.add_argument("--session", default="1", help="session label (default 1)")
    ap.add_argument("--protocol", default="protocols/paper.toml")
    ap.add_argument("--stimuli", help="stimulus set folder (default: the protocol's set, built if needed)")
    ap.add_argument("--results", default="results", help="results folder (default ./results)")
    mode = ap.add_mutually_exclusive_group()
    mode.add_argument("--windowed", dest="mode", action="store_const", const="windowed")
    mode.add_argument("--fullscreen", dest="mode", action="store_const", const="fullscreen")
    mode.add_argument("--offscreen", dest="mode", action="store_const", const="offscreen",
                      help="render into an EGL framebuffer, no window (with --autopilot or --replay)")
    ap.add_argument("--size", default="1280x720", help="window or framebuffer size WxH (windowed/offscreen)")
    ap.add_argument("--screen", type=int, default=0, help="monitor index for the window")
    ap.add_argument("--resume", action="store_true", help="continue an aborted or killed session")
    ap.add_argument("--force", action="store_true", help="start over, keeping the old files as *.bak-<time>")
    ap.add_argument("--long-session", action="store_true",
                    help="run a design planned past 3 hours at the protocol's timing, which is refused without it")
    ap.add_argument("--alike-label", action="store_true",
                    help="record a new participant whose label differs from an existing one's only by case or "
                         "leading zeros (1 beside sub-01), which is refused without it")
    ap.add_argument("--autopilot", action="store_true",
                    help="a model observer answers from the figures on the screen (tests, demos)")
    ap.add_argument("--observer", choices=OBSERVERS, default="template",
                    help="with --autopilot: which model observer (default template; see observers/models.py)")
    ap.add_argument("--observer-params", help="with --autopilot: TOML file of observer parameters")
    ap.add_argument("--replay", metavar="FILE",
                    help="replay a fixed schedule of keys and clicks (JSON, experiment/script.py): the conformance "
                    "test between this and the online page; the session is marked simulated")
    ap.add_argument("--speed", type=float, default=1.0, help="divide every presentation and waiting time by N")
    ap.add_argument("--allow-shrink", action="store_true",
                    help="run even when the search display does not fit the window at the protocol's sizes: "
                    "everything is drawn smaller, by a factor recorded in the sidecar (Display.FigureScale)")
    ap.add_argument("--screenshots", help="save each search display as PNG in this folder (for checks: saving "
                    "takes time before the onset frame, which is then counted as dropped)")
    return ap.parse_args(argv)


def _size(text: str) -> tuple[int, int]:
    try:
        width, height = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise RecordError(f"--size must be WIDTHxHEIGHT in pixels, e.g. 1280x720, got {text!r}") from None
    if not (64 <= width <= 16384 and 64 <= height <= 16384):
        raise RecordError(f"--size {text}: each side must be 64-16384 pixels")
    return width, height


def _resume_command(args) -> str:
    """The command line that continues this session (its own options, without --force)."""
    out = ["run_session", "--subject", args.subject, "--session", args.session, "--protocol", args.protocol]
    for flag, value in (("--stimuli", args.stimuli), ("--results", args.results)):
        if value:
            out += [flag, value]
    return " ".join(shlex.quote(v) for v in out + ["--resume"])


SOFTWARE_RENDERERS = ("llvmpipe", "softpipe", "swrast", "swiftshader", "software")


def _display_doubts(display) -> list[str]:
    """What makes a display's frame times doubtful for a timed study: a software renderer (no GPU), no vsync."""
    doubts = []
    name = str(getattr(display, "renderer_name", "") or "")
    if any(s in name.lower() for s in SOFTWARE_RENDERERS):
        doubts.append(f"a software renderer ({name}): frames may come late under load, not a GPU's")
    if not display.vsync:
        doubts.append("no vsync: frames are paced by the clock, not the screen's refresh")
    return doubts


def _clock_backwards(runs: list[dict], now: str) -> str | None:
    """What is wrong where this machine's clock reads earlier than an earlier run of the session
    started or ended (a resume after the clock was set back, a laptop's clock reset); None if not."""
    import datetime as dt
    try:
        at = dt.datetime.fromisoformat(now)
        seen = [dt.datetime.fromisoformat(t) for r in runs for t in (r.get("Start"), r.get("End")) if t]
    except (TypeError, ValueError):
        return None
    latest = max(seen, default=None)
    if latest is None or at >= latest:
        return None
    return f"the clock reads {now}, earlier than this session's earlier run at {latest.isoformat()}"


def _cause(err: OSError) -> str:
    """An OSError raised while a session runs, as it was: a file's (named) or the system's (a display's
    sleep, a signal), never called a write it was not."""
    if err.filename:
        return cannot_write(err)
    return f"the system said {err.strerror or err} ({type(err).__name__}, errno {err.errno}), not while writing a file"


def main(argv: list[str] | None = None) -> int:
    handle_signals()
    args = parse(sys.argv[1:] if argv is None else argv)
    try:
        return _main(args)
    except KeyboardInterrupt as err:
        return interrupted(err, f"every finished trial is on disk in {args.results}; continue with: "
                                f"{_resume_command(args)}")


@dataclass
class _Setup:
    """What a session is run with, once the command line has been checked."""

    mode: str
    protocol: object
    stim: object
    seed: int
    observer: object = None  # the model observer's parameters (--autopilot)
    replay: list | None = None  # the schedule's steps (--replay)
    display: object = None
    layout: object = None

    @property
    def simulated(self) -> bool:
        return self.observer is not None or self.replay is not None


def _main(args) -> int:
    mode = args.mode or "fullscreen"
    try:
        subject = validate_label("subject", args.subject)
        session = validate_label("session", args.session)
        if not 0.1 <= args.speed <= 1000:  # nan fails too
            raise RecordError(f"--speed must be a number from 0.1 to 1000 (a 1.5 s hold shown for 1.5 ms at most), "
                              f"got {args.speed}")
        args.size = _size(args.size)
        if args.autopilot and args.replay:
            raise RecordError("--autopilot and --replay each answer the session: give one")
        if mode == "offscreen" and not (args.autopilot or args.replay):
            raise RecordError("--offscreen has no participant input; use it with --autopilot or --replay")
        protocol = load_protocol(args.protocol)
        # what the results folder says comes before any build: a look-alike label, nothing to resume
        check_before_start(Path(args.results), protocol.study.name, subject, session, resume=args.resume,
                           alike=args.alike_label)
        stim = stimulus_set_for(protocol, args.stimuli)
        setup = _Setup(mode, protocol, stim, session_seed(subject, session, protocol.study.name),
                       load_params(args.observer_params, args.observer) if args.autopilot else None,
                       load_schedule(args.replay) if args.replay else None)
    except (CommandError, ValueError, OSError) as err:
        return report(err, where=args.results)
    print(f"stimulus set: {stim.path} ({_walkers(stim)})")
    # the display first: a start it refuses (no display, a window too small) leaves no records behind
    opened = _open_display(args, mode, protocol, stim)
    if opened is None:
        return 2
    setup.display, setup.layout = opened
    observer = setup.observer
    try:
        mode = StartMode(resume=args.resume, force=args.force, simulated=setup.simulated, long_ok=args.long_session)
        sidecar = {"Speed": args.speed, "Autopilot": args.autopilot,
                   **({"Observer": observer.model_dump(), "ObserverSeed": setup.seed} if observer is not None else {}),
                   **({"Replay": str(args.replay)} if setup.replay is not None else {}),
                   "Runs": [], "Status": "running", "StartTime": stamp(), "EndTime": None}
        start = start_session(Path(args.results), protocol, stim, subject, session=session, mode=mode,
                              sidecar_extra=sidecar)
    except SessionComplete as done:
        setup.display.close()
        print(f"completed: {done}")
        return 0
    except (RecordError, OSError) as err:
        setup.display.close()
        return report(err, where=args.results)
    try:
        return _run(args, setup, start)
    finally:
        start.close()


def _walkers(stim) -> str:
    """What the set's walkers are, for the experimenter: built-in synthetic ones or a capture."""
    dataset = stim.manifest.get("dataset")
    n = len(stim.manifest.get("inputs", []))
    if dataset == "demo":
        return f"{n} built-in synthetic walkers, not motion capture"
    return f"{n} recorded walkers from {dataset}"


def _open_display(args, mode, protocol, stim):
    """(display, layout), or None after printing why the session cannot be shown."""
    from .display import DisplayError, open_display
    from .layout import make_layout
    try:
        display = open_display(mode, args.screen, args.size, stim.display_rate)
    except DisplayError as err:
        print(f"error: {err}; nothing was recorded", file=sys.stderr)
        return None
    layout = make_layout(protocol.display, protocol.monitor, protocol.figures, display.size,
                         screen_width_px=display.screen_width_px)
    if layout.scale < 1.0:
        need = (f"the search display does not fit the {display.size[0]}x{display.size[1]} window at "
                f"{layout.ppd:.1f} px/degree: figures would be drawn at {100 * layout.scale:.1f} % of the protocol's "
                "sizes")
        if not args.allow_shrink:
            display.close()
            print(f"error: {need}. Use a larger screen or window, or smaller sizes or a shorter viewing distance in "
                  f"{args.protocol}, or pass --allow-shrink to run smaller with the scale recorded; "
                  f"nothing was recorded",
                  file=sys.stderr)
            return None
        print(f"warning: {need} (--allow-shrink; recorded as Display.FigureScale)", file=sys.stderr)
    return display, layout


def _run(args, setup: _Setup, start) -> int:
    meta, sidecar, tsv = start.meta, start.sidecar, start.tsv
    remaining = [t for t in start.trials if t.trial not in start.done]
    run_info = _run_info(setup, meta, remaining)
    meta["Runs"].append(run_info)
    meta["Status"] = "running"
    log = _begin(args, setup, start)
    if log is None:
        return 2
    from .session import Aborted
    sess, inputs, driver = _session(args, setup, start, remaining, run_info=run_info, log=log)
    status, unsaved = "completed", False
    # the first trial still to do was shown before by every earlier run that ended inside it
    shown = sum(r.get("InProgressTrial") == remaining[0].trial for r in meta["Runs"][:-1]) if remaining else 0
    try:
        sess.run(remaining, resumed=len(remaining) < len(start.trials), shown_before=shown)
    except Aborted:
        status = "aborted"
    except (RecordError, OSError) as err:  # the disk (or the system): its real cause, the sidecar says aborted
        status = f"aborted: {_cause(err) if isinstance(err, OSError) else err}; once it is put right, continue with " \
                 "--resume"
    except KeyboardInterrupt as err:
        status = "aborted: interrupted" if not isinstance(err, core.commands.Terminated) else "aborted: terminated"
        raise
    except BaseException as err:
        status = f"aborted: {type(err).__name__}: {err}"
        raise
    finally:
        log.close()
        inputs.close()
        if driver is not None:
            driver.close()
        setup.display.close()
        run_info.update(End=stamp(), Status=status, InProgressTrial=sess.in_progress)
        finished = len(finished_trials(tsv))
        end_session(meta, finished, status.split(":")[0], stamp())
        try:
            write_json(sidecar, meta)
        except OSError as err:
            unsaved = True  # a session whose last write failed exits non-zero
            print(f"error: the sidecar could not be updated ({cannot_write(err, sidecar)}); it still says running. "
                  f"The {finished} finished trials are in {tsv}; once it can be written to, --resume "
                  f"{'puts the sidecar right' if finished == len(meta['Design']['Trials']) else 'continues'}",
                  file=sys.stderr)
    return _said(args, setup, meta, tsv, status=status, finished=finished, unsaved=unsaved)


def _run_info(setup: _Setup, meta: dict, remaining: list) -> dict:
    """This run's entry in the sidecar's Runs, with the display's doubts said on the terminal too."""
    protocol, display, layout, mode = setup.protocol, setup.display, setup.layout, setup.mode
    run_info = run_entry(stamp(), {"Mode": mode, "Resolution": list(display.size),
                                   "ScreenWidthPx": display.screen_width_px,
                                   "MeasuredRefreshHz": round(display.refresh_hz, 3), "ModeRefreshHz": display.mode_hz,
                                   "VSync": display.vsync, "FigureScale": round(layout.scale, 4),
                                   "GLRenderer": display.renderer_name},
                         first_trial=remaining[0].trial if remaining else None)
    if not display.vsync:
        run_info["Display"]["Pacing"] = f"no vsync: frames paced by the clock at {display.refresh_hz:g} Hz"
    doubts = _display_doubts(display)
    if doubts:
        run_info["Display"]["Warnings"] = doubts
        print(f"warning: {'; '.join(doubts)} (kept in the session's sidecar)")
    expected = protocol.monitor.expected_refresh_hz
    if expected and display.vsync and abs(display.refresh_hz - expected) > 1:
        print(f"warning: measured refresh {display.refresh_hz:.2f} Hz, the protocol expects {expected} Hz",
              file=sys.stderr)
    backwards = _clock_backwards(meta["Runs"], run_info["Start"])
    if backwards:
        run_info["ClockBackwards"] = backwards
        print(f"warning: {backwards}; the trials' onset times of this run are on another clock than the earlier "
              "runs' (the RTs are not: each is timed within its trial)", file=sys.stderr)
    return run_info


def _begin(args, setup: _Setup, start):
    """The session's table opened and its sidecar and participant written: the TrialLog, or None when
    that failed (said; nothing left that says a session ran)."""
    tsv, sidecar, meta, display = start.tsv, start.sidecar, start.meta, setup.display
    writing, log = tsv, None
    try:
        start.begin()
        log = TrialLog(tsv)
        writing = sidecar
        write_json(sidecar, meta)
        writing = Path(args.results) / "participants.tsv"
        start.started()
    except (OSError, RecordError) as err:
        if log is not None:
            log.close()
        start.undo()  # nothing left that says a session ran: no table, no running sidecar, no participant
        display.close()
        print(f"error: {cannot_write(err, writing) if isinstance(err, OSError) else err}; nothing was run",
              file=sys.stderr)
        return None

    return log


def _session(args, setup: _Setup, start, remaining: list, *, run_info: dict, log):
    """The Session that runs the remaining trials, its inputs and what answers it (the autopilot, a
    replay, or None: a participant)."""
    from .autopilot import Autopilot
    from .figure_bank import FigureBank
    from .inputs import Inputs
    from .script import Replay
    from .session import Session
    protocol, stim, display, layout = setup.protocol, setup.stim, setup.display, setup.layout
    meta, sidecar = start.meta, start.sidecar
    inputs = Inputs(display)
    d = protocol.display
    # an adaptive trial may show its target at any of the stimuli's levels
    keys = {(t.target, None) for t in remaining} | {(t.target, m) for t in remaining
                                                    for m in ([t.m] if t.m is not None else protocol.stimuli.levels)}
    keys |= {(w, 0.0) for t in remaining for w in t.distractors}
    figures = FigureBank(stim, keys, d.view_azimuth_deg, layout.figure_px,
                         bone_px=d.bone_width_deg * layout.ppd * layout.scale,
                         joint_px=d.joint_size_deg * layout.ppd * layout.scale, colour=d.figure_colour)
    driver = None
    if args.autopilot:
        # a resumed session's observer continues from its own stream: seed + the trials already done
        participant = ModelParticipant.create(stim, protocol, setup.observer)
        driver = Autopilot(display, inputs, participant, setup.seed + len(meta["Design"]["Trials"]) - len(remaining),
                           speed=args.speed)
    elif setup.replay is not None:
        driver = Replay(inputs, setup.replay, args.speed, display, shots=Path(args.screenshots) if args.screenshots
                        else None)
    def display_changed(change: dict) -> None:
        run_info["DisplayChanges"].append(change)
        write_json(sidecar, meta)
    levels = level_chooser(protocol, stim, meta["Seed"], recorded_levels(start.tsv))
    sess = Session(protocol, display, inputs, layout, figures, args.speed, driver,
                   Path(args.screenshots) if args.screenshots else None, log.append, setup.simulated,
                   on_display_change=display_changed, levels=levels)
    return sess, inputs, driver


def _said(args, setup: _Setup, meta: dict, tsv, *, status: str, finished: int, unsaved: bool) -> int:
    """The run's last lines, and its exit status."""
    if status.startswith("aborted: "):
        print(f"error: {status.removeprefix('aborted: ')}", file=sys.stderr)
    print(f"{status.split(':')[0]}: {tsv} ({finished} of {len(meta['Design']['Trials'])} trials)"
          + ("; its sidecar still says running" if unsaved else "")
          + (f"; continue it with: {_resume_command(args)}" if (status != "completed" or unsaved)
             and finished < len(meta["Design"]["Trials"]) else ""))
    if setup.observer is not None:
        print(f"answered by the {setup.observer.observer} model observer (--autopilot): "
              f"{PREDICTS[setup.observer.observer]}")
    return 0 if status == "completed" and not unsaved else 1




if __name__ == "__main__":
    sys.exit(main())
