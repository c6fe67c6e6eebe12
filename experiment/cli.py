"""`run_session`: one participant's session of the gait search task.

    run_session --subject 03 [--session 1] [--protocol protocols/paper.toml] [--stimuli DIR]
                [--results DIR] [--windowed | --fullscreen | --offscreen] [--screen N]
                [--resume] [--force] [--autopilot] [--speed N] [--screenshots DIR]
"""
from __future__ import annotations

import argparse
import datetime as dt
import json
import shutil
import subprocess
import sys
from pathlib import Path

import synthesis
from observers import OBSERVERS, PREDICTS, ModelParticipant, load_params
from stimuli import (BuildError, ProtocolError, StimulusSetError, build_set, default_set_path, load,
                     load_protocol, walks_from_dataset)
from stimuli.protocol import protocol_hash

from .design import TrialSpec, make_trials, session_seed
from .records import COLUMNS, TASK, RecordError, TrialLog, finished_trials, session_paths, validate_label, write_json_atomic


def _git_commit() -> str | None:
    try:
        out = subprocess.run(["git", "rev-parse", "HEAD"], cwd=Path(__file__).parent, capture_output=True, text=True,
                             timeout=5)
        return out.stdout.strip() or None if out.returncode == 0 else None
    except (OSError, subprocess.TimeoutExpired):
        return None


def _stamp() -> str:
    return dt.datetime.now(dt.timezone.utc).astimezone().isoformat(timespec="seconds")


def stimulus_set_for(protocol, path: str | None):
    """The given set, or the protocol's default set (built first if it is missing or out of date)."""
    if path:
        return load(path)
    walks = walks_from_dataset(protocol.stimuli.dataset, protocol)
    out = default_set_path(protocol, walks.label)
    stim, status = build_set(protocol, walks, out, progress=True)
    if status == "built":
        print(f"built the stimulus set {out}")
    return stim


def parse(argv):
    ap = argparse.ArgumentParser(prog="run_session", description="Run one session of the gait search task.")
    ap.add_argument("--subject", required=True, help="participant label, letters and digits (BIDS)")
    ap.add_argument("--session", default="1", help="session label (default 1)")
    ap.add_argument("--protocol", default="protocols/paper.toml")
    ap.add_argument("--stimuli", help="stimulus set folder (default: the protocol's set, built if needed)")
    ap.add_argument("--results", default="results", help="results folder (default ./results)")
    mode = ap.add_mutually_exclusive_group()
    mode.add_argument("--windowed", dest="mode", action="store_const", const="windowed")
    mode.add_argument("--fullscreen", dest="mode", action="store_const", const="fullscreen")
    mode.add_argument("--offscreen", dest="mode", action="store_const", const="offscreen",
                      help="render into an EGL framebuffer, no window (with --autopilot)")
    ap.add_argument("--size", default="1280x720", help="window or framebuffer size WxH (windowed/offscreen)")
    ap.add_argument("--screen", type=int, default=0, help="monitor index for the window")
    ap.add_argument("--resume", action="store_true", help="continue an aborted or killed session")
    ap.add_argument("--force", action="store_true", help="start over, keeping the old files as *.bak-<time>")
    ap.add_argument("--autopilot", action="store_true",
                    help="a model observer answers from the figures on the screen (tests, demos)")
    ap.add_argument("--observer", choices=OBSERVERS, default="template",
                    help="with --autopilot: which model observer (default template; see observers/models.py)")
    ap.add_argument("--observer-params", help="with --autopilot: TOML file of observer parameters")
    ap.add_argument("--speed", type=float, default=1.0, help="divide every presentation and waiting time by N")
    ap.add_argument("--screenshots", help="save each search display as PNG in this folder (for checks: saving "
                    "takes time before the onset frame, which is then counted as dropped)")
    return ap.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    args = parse(sys.argv[1:] if argv is None else argv)
    mode = args.mode or "fullscreen"
    try:
        subject = validate_label("subject", args.subject)
        session = validate_label("session", args.session)
        if args.speed <= 0:
            raise RecordError(f"--speed must be positive, got {args.speed}")
        if mode == "offscreen" and not args.autopilot:
            raise RecordError("--offscreen has no participant input; use it with --autopilot")
        protocol = load_protocol(args.protocol)
        tsv, sidecar = session_paths(Path(args.results), subject, session)
        if tsv.exists() and not (args.resume or args.force):
            raise RecordError(f"{tsv} exists: pass --resume to continue that session, or --force to start over "
                              "(the old files are kept as *.bak-<time>)")
        if args.resume and not tsv.exists():
            raise RecordError(f"--resume: there is no session at {tsv}")
        stim = stimulus_set_for(protocol, args.stimuli)
        observer = load_params(args.observer_params, args.observer) if args.autopilot else None
    except (RecordError, ProtocolError, StimulusSetError, BuildError, synthesis.BVHError, ValueError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2

    seed = session_seed(subject, session, protocol.study.name)
    if args.resume:
        meta = json.loads(sidecar.read_text())
        problems = []
        if meta["ProtocolSettingsSHA256"] != protocol_hash(protocol):
            problems.append("the protocol's settings differ")
        if meta["StimulusManifestSHA256"] != stim.manifest_sha256():
            problems.append("the stimulus set differs")
        if problems:
            print(f"error: cannot resume {tsv}: {' and '.join(problems)} from the session's start", file=sys.stderr)
            return 2
        trials = [TrialSpec.from_dict(t) for t in meta["Design"]["Trials"]]
        done = set(finished_trials(tsv))
    else:
        if args.force and tsv.exists():
            suffix = dt.datetime.now().strftime("%Y%m%dT%H%M%S")
            for p in (tsv, sidecar):
                if p.exists():
                    shutil.move(p, p.with_name(p.name + f".bak-{suffix}"))
        tsv.parent.mkdir(parents=True, exist_ok=True)
        missing = [m for m in protocol.stimuli.levels if m not in stim.levels]
        if missing:
            print(f"error: the stimulus set {stim.path} has no stimuli at m = {missing} that the protocol asks for",
                  file=sys.stderr)
            return 2
        trials = make_trials(stim.targets, stim.walkers, protocol.stimuli.levels,
                             protocol.design.repetitions, protocol.design.practice_trials, protocol.trial.distractors,
                             protocol.design.break_every, seed)
        done = set()
        meta = {
            "TaskName": TASK,
            "Software": {"name": "gait-exaggeration", "version": synthesis.__version__, "git_commit": _git_commit()},
            "Protocol": protocol.path, "ProtocolSHA256": protocol.sha256,
            "ProtocolSettingsSHA256": protocol_hash(protocol), "ProtocolSettings": protocol.content(),
            "StimulusSet": str(stim.path), "StimulusManifestSHA256": stim.manifest_sha256(),
            "Seed": seed, "SeedFrom": "SHA-256 of '<study>/sub-<subject>/ses-<session>', first 63 bits",
            "Design": {"Trials": [t.as_dict() for t in trials]},
            "Speed": args.speed, "Autopilot": args.autopilot, "simulated": bool(args.autopilot),
            **({"Observer": observer.model_dump(), "ObserverSeed": seed} if observer is not None else {}),
            "Runs": [], "Status": "running", "StartTime": _stamp(), "EndTime": None,
            "Columns": {k: {"Description": v} for k, v in COLUMNS.items()},
        }
        meta["Columns"]["rt"]["Units"] = "s"
        meta["Columns"]["onset_time"]["Units"] = "s"
    remaining = [t for t in trials if t.trial not in done]
    return _run(args, mode, protocol, stim, meta, sidecar, tsv, remaining, subject, session, seed, observer)


def _run(args, mode, protocol, stim, meta, sidecar, tsv, remaining, subject, session, seed, observer) -> int:
    from .autopilot import Autopilot
    from .display import DisplayError, open_display
    from .figures import FigureBank
    from .inputs import Inputs
    from .layout import make_layout
    from .session import Aborted, Session

    width, height = (int(v) for v in args.size.lower().split("x"))
    try:
        display = open_display(mode, args.screen, (width, height), stim.display_rate)
    except DisplayError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    run_info = {"Start": _stamp(), "End": None, "Status": "running", "FirstTrial": remaining[0].trial if remaining else None,
                "Display": {"Mode": mode, "Resolution": list(display.size), "ScreenWidthPx": display.screen_width_px,
                            "MeasuredRefreshHz": round(display.refresh_hz, 3), "ModeRefreshHz": display.mode_hz,
                            "VSync": display.vsync,
                            "GLRenderer": display.renderer_name}}
    if not display.vsync:
        run_info["Display"]["Pacing"] = f"no vsync: frames paced by the clock at {display.refresh_hz:g} Hz"
    expected = protocol.monitor.expected_refresh_hz
    if expected and display.vsync and abs(display.refresh_hz - expected) > 1:
        print(f"warning: measured refresh {display.refresh_hz:.2f} Hz, the protocol expects {expected} Hz", file=sys.stderr)
    meta["Runs"].append(run_info)
    meta["Status"] = "running"
    write_json_atomic(sidecar, meta)

    inputs = Inputs(display)
    layout = make_layout(protocol.display, protocol.monitor, protocol.figures, display.size, display.screen_width_px)
    d = protocol.display
    keys = {(t.target, None) for t in remaining} | {(t.target, t.m) for t in remaining}
    keys |= {(w, 0.0) for t in remaining for w in t.distractors}
    figures = FigureBank(stim, keys, d.view_azimuth_deg, layout.figure_px, d.bone_width_deg * layout.ppd * layout.scale,
                         d.joint_size_deg * layout.ppd * layout.scale, d.figure_colour)
    autopilot = None
    if args.autopilot:
        # a resumed session's observer continues from its own stream: seed + the trials already done
        participant = ModelParticipant.create(stim, protocol, observer)
        autopilot = Autopilot(display, inputs, participant, seed + len(meta["Design"]["Trials"]) - len(remaining),
                              args.speed)
    log = TrialLog(tsv)
    sess = Session(protocol, display, inputs, layout, figures, subject, session, args.speed, autopilot,
                   Path(args.screenshots) if args.screenshots else None, log.append, bool(args.autopilot))
    status = "completed"
    try:
        if remaining:
            sess.wait_screen("instructions")
        for k, spec in enumerate(remaining):
            sess.run_trial(spec)
            nxt = remaining[k + 1] if k + 1 < len(remaining) else None
            if nxt is not None and spec.practice and not nxt.practice:
                sess.wait_screen("practice_done")
            elif nxt is not None and nxt.block != spec.block:
                sess.wait_screen("break")
        sess.wait_screen("end", timeout=2.0 / args.speed)
    except Aborted:
        status = "aborted"
    except BaseException as err:
        status = f"aborted: {type(err).__name__}: {err}"
        raise
    finally:
        log.close()
        inputs.close()
        if autopilot is not None:
            autopilot.close()
        display.close()
        run_info.update(End=_stamp(), Status=status)
        finished = len(finished_trials(tsv))
        meta.update(Status="completed" if finished == len(meta["Design"]["Trials"]) else status.split(":")[0],
                    EndTime=_stamp(), TrialsFinished=finished)
        write_json_atomic(sidecar, meta)
    print(f"{status}: {tsv} ({len(finished_trials(tsv))} of {len(meta['Design']['Trials'])} trials)")
    if observer is not None:
        print(f"answered by the {observer.observer} model observer (--autopilot): {PREDICTS[observer.observer]}")
    return 0 if status == "completed" else 1


if __name__ == "__main__":
    sys.exit(main())
