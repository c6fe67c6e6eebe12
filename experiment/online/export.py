"""`export_online`: a protocol and its stimulus set as a static jsPsych experiment folder.

    export_online --protocol protocols/paper.toml [--stimuli DIR] --out DIR [--subjects 01-40]
                  [--sessions 1] [--autopilot [--observer template|norm] [--observer-params FILE]]
                  [--jatos] [--force]

The folder runs from any static web server and, as `<out>.jzip` (--jatos), imports into JATOS as a
study with one component, index.html:

    index.html           the page (jatos.js is used when JATOS serves it), with the loading screen
    jspsych/             jsPsych 8, copied from experiment/online/web/node_modules (npm, package-lock.json)
    gait-search.js       the task's interpreter as jsPsych plugins; experiment.js: the session around it
    study.json           the task (experiment/task.py's definition: sequence, phases, look, strings), the
                         protocol's presentation settings, the bones, the clip index, the files with
                         their SHA-256 and size, provenance (export_id, protocol, stimulus manifest)
    sessions/            one trial list per planned subject and session: a participant's page downloads
                         its own only
    designs.json         every planned trial list and seed together, for import_online (the page never
                         loads it)
    clips.bin            every clip the trials show, float32 (frames, points, 2), projected as
                         run_session projects them, in figure heights from the figure's centre
    autopilot.json       (--autopilot only, for tests and demos) the model observer's answers

Every file the page runs is sealed: index.html names each script's and style sheet's SHA-384
(Subresource Integrity: the browser refuses a changed file) and study.json's SHA-256, and study.json
names the SHA-256 of the data files, which the page checks before it starts. Results come back as JSON lines
(experiment.js) that `import_online` turns into the BIDS records run_session writes.
"""
from __future__ import annotations

import argparse
import base64
import hashlib
import html
import json
import math
import os
import re
import shutil
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
from tqdm.auto import tqdm

from core.atomic import clear_leftovers, new_folder
from core.commands import CommandError, handle_signals, interrupted, report
from core.provenance import software
from observers import OBSERVERS, ModelParticipant, load_params
from stimuli import load_protocol
from stimuli.protocol import PLATFORM_IDS, protocol_hash
from stimuli.store import foreign_folder, project

from ..autopilot import Autopilot
from ..design import achieved_levels, adaptive_settings, check_length, planned_length, session_design
from ..records import session_sidecar, validate_label
from ..task import definition

FORMAT = "gait-online/2"
# JATOS's worker types a batch allows: what its study links can be (JATOS 3.7+ names)
WORKER_TYPES = ("Jatos", "PersonalSingle", "PersonalMultiple", "GeneralSingle", "GeneralMultiple")
WEB = Path(__file__).parent / "web"
SCRIPTS = ("adaptive.js", "gait-search.js", "experiment.js")  # the page's own, in the order it loads them
# what a participant's page may download (study.json, its trial list, the clips): about 13 s on a
# 10 Mbit/s line; protocols/paper.toml takes 2.8 MB, protocols/adaptive.toml (33 levels) 10.0 MB
DOWNLOAD_BUDGET_BYTES = 16_000_000
JSPSYCH = WEB / "node_modules" / "jspsych"


class ExportError(CommandError, ValueError):
    """An export cannot be made as asked; the message says why and what to do."""


DIR_NAME = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_.-]{0,99}")
# path segments of JATOS's own URLs: a study assets folder named so would shadow or be refused
RESERVED_DIR_NAMES = {"jatos", "publix", "public", "assets", "api", "study_assets", "study_assets_root"}


def check_dir_name(name: str) -> str:
    """The export folder's name as JATOS's study folder (dirName), or ExportError: letters, digits,
    '_', '-' and '.', no whitespace, not one of the names JATOS's URLs use."""
    if not DIR_NAME.fullmatch(name) or name.lower() in RESERVED_DIR_NAMES:
        raise ExportError(f"--out {name!r}: with --jatos the folder's name becomes the JATOS study folder, which must "
                          "be 1-100 letters, digits, '_', '-' or '.' (no spaces) and not one of "
                          f"{', '.join(sorted(RESERVED_DIR_NAMES))}; choose another --out")
    return name


def subject_labels(text: str) -> list[str]:
    """'01-40' (zero-padded like its first label) or '03,07,12' or a mix: the planned subject labels."""
    labels = []
    for part in (p.strip() for p in text.split(",") if p.strip()):
        if "-" in part:
            lo, _, hi = part.partition("-")
            if not (lo.isdigit() and hi.isdigit() and int(lo) <= int(hi)):
                raise ExportError(f"--subjects {part!r}: a range is FIRST-LAST in whole numbers, e.g. 01-40")
            labels += [str(k).zfill(len(lo)) for k in range(int(lo), int(hi) + 1)]
        else:
            labels.append(part)
    if not labels:
        raise ExportError("--subjects names no subject")
    for label in labels:
        validate_label("subject", label)
    if len(set(labels)) != len(labels):
        raise ExportError("--subjects lists a label twice")
    return labels


def clip_key(walker: str, m: float | None) -> str:
    """The name of a clip in study.json's clip index (and in the trial lists that show it)."""
    return f"{walker}|original" if m is None else f"{walker}|{m + 0.0:.6f}"


def _clips(stim, protocol) -> tuple[dict, bytes]:
    """Every clip a trial can show, projected and normalised: (index, bytes of clips.bin)."""
    keys = [(t, None) for t in stim.targets] + [(t, m) for t in stim.targets for m in protocol.stimuli.levels]
    keys += [(w, 0.0) for w in stim.walkers if (w, 0.0) not in keys]
    floor = stim.manifest["skeleton"]["floor_cm"]
    height = stim.standing_height()
    index, chunks, offset = {}, [], 0
    for walker, m in keys:
        view = project(stim.positions(walker, m), protocol.display.view_azimuth_deg)
        xy = np.stack([view[..., 0] / height, -(view[..., 1] - floor - height / 2) / height], axis=-1)
        data = np.ascontiguousarray(xy, dtype="<f4").tobytes()
        index[clip_key(walker, m)] = {"offset": offset, "frames": int(xy.shape[0]), "points": int(xy.shape[1]),
                                      "source_sha256": stim.entry(walker, m)["sha256"],
                                      "sha256": hashlib.sha256(data).hexdigest()}
        chunks.append(data)
        offset += len(data)
    return index, b"".join(chunks)


def _autopilot(stim, protocol, observer, sessions: dict) -> dict:
    """The model observer's answers to every planned session, drawn as run_session --autopilot draws
    them (one stream per session from its seed, one trial after another). A trial whose level the
    page chooses (the adaptive design) has an answer at each candidate level (`by_level`, in the
    order of the settings' levels), each from its own stream (the session's seed, the trial, the level)."""
    participant = ModelParticipant.create(stim, protocol, observer)
    levels = adaptive_settings(protocol).levels if protocol.design.kind == "adaptive" else ()
    achieved = achieved_levels(stim)

    def answer(spec, rng):
        res = participant.answer([spec], rng)
        n = int(res["n_clicks"][0])
        return {"order": [int(v) for v in res["order"][0, :n]],
                "times": [round(float(v), 6) for v in res["click_times"][0, :n]]}
    out = {}
    for key, (seed, trials) in sessions.items():
        rng = np.random.default_rng(seed)
        plans = {}
        for spec in trials:
            if spec.m is None:
                plans[str(spec.trial)] = {"by_level": [
                    answer(replace(spec, m=m, achieved_m=achieved.get((spec.target, m))),
                           np.random.default_rng([seed, spec.trial, k])) for k, m in enumerate(levels)]}
            else:
                plans[str(spec.trial)] = answer(spec, rng)
        out[key] = {"observer": observer.model_dump(), "seed": str(seed), "trials": plans}  # 63 bits: a string for JS
    return out


def _adaptive(protocol, stim) -> dict | None:
    """study.json's `adaptive`: what the page's chooser (web/adaptive.js) is given, and for each
    target the clip and the achieved level at each candidate level (in the settings' order), so the
    page holds no rule for naming clips; None for a fixed design."""
    if protocol.design.kind != "adaptive":
        return None
    settings = adaptive_settings(protocol)
    achieved = achieved_levels(stim)
    return {"settings": settings.as_dict(),
            "target_clips": {t: [clip_key(t, m) for m in settings.levels] for t in stim.targets},
            "achieved": {t: [achieved.get((t, m)) for m in settings.levels] for t in stim.targets}}


def _copy(src: Path, dst: Path) -> None:
    """shutil.copyfile, with an error that names where it was writing (not the file it read)."""
    try:
        shutil.copyfile(src, dst)
    except OSError as err:
        raise OSError(err.errno, err.strerror, str(dst)) from None


def export(protocol, stim, out: Path, subjects: list[str], *, sessions: list[str], observer=None,
           force: bool = False, jatos: bool = False, testing: bool = False, long_ok: bool = False) -> Path:
    """Write the export folder (to a temporary folder beside `out`, renamed into place when whole) and
    with `jatos` its JATOS archive <out>.jzip, made from the new folder before it is put in place:
    the old archive is removed first and the new one renamed in last, so no folder ever stands beside
    an archive of another export. `testing` (implied by an `observer`: the model observer's answers)
    makes an export for tests and demos: only there does the page take ?autopilot= and ?speed=, and
    every session recorded with it is simulated."""
    if not (JSPSYCH / "dist" / "index.browser.min.js").is_file():
        raise ExportError(f"jsPsych is not installed in {WEB}: run `npm ci --prefix {WEB}` (it installs the version "
                          "package-lock.json pins)")
    out = Path(out)
    if jatos:
        check_dir_name(out.name)
    foreign = foreign_folder(out, "study.json", "gait-online/")
    if foreign:  # a results folder, a stimulus set, a lab's files: never replaced, --force or not
        raise ExportError(f"{out} is not an export of export_online (it holds {', '.join(foreign)}); nothing is "
                          "replaced, with or without --force: choose another --out")
    if out.exists() and any(out.iterdir()) and not force:
        raise ExportError(f"{out} exists; pass --force to replace it, or choose another --out")
    missing = [m for m in protocol.stimuli.levels if m not in stim.levels]
    if missing:
        raise ExportError(f"the stimulus set {stim.path} has no stimuli at m = {missing} that the protocol asks for")
    keys = [(s, ses) for s in subjects for ses in sessions]
    # a study of hundreds of participants takes a while: a bar where someone watches (never in a log)
    bar = tqdm(keys, desc="trial lists", unit="session", disable=not sys.stderr.isatty(), leave=False)
    planned = {f"{s}/{ses}": session_design(protocol, stim, s, ses) for s, ses in bar}
    for _, trials in list(planned.values())[:1]:  # every session of a design has its length
        check_length(protocol, len(trials), long_ok=long_ok)
    files = {}

    def put(folder: Path, name: str, data: bytes) -> None:
        (folder / name).write_bytes(data)
        files[name.split(".")[0]] = {"name": name, "sha256": hashlib.sha256(data).hexdigest(), "bytes": len(data)}

    out.parent.mkdir(parents=True, exist_ok=True)
    archive_made: list[Path] = []
    try:
        _write_export(protocol, stim, out, planned, files=files, put=put, observer=observer, jatos=jatos,
                      made=lambda a: archive_made.append(a),
                      testing=testing or observer is not None)
    except BaseException:
        for a in archive_made:
            a.unlink(missing_ok=True)
        raise
    return out


def try_url(protocol, subject: str) -> str:
    """The local link that opens the export as its first participant would (this machine only), with
    test values for the recruiting platform's IDs, which the page requires."""
    ids = PLATFORM_IDS.get(protocol.online.platform, ())
    return f"http://127.0.0.1:8000/?subject={subject}" + "".join(f"&{name}=TEST_{name.upper()}" for name in ids)


def _online(online) -> dict:
    """What the page needs of the protocol's [online]: the platform, the link parameters that
    identify its participant (the first is their own ID), where to send them back and with which code."""
    return {"platform": online.platform, "ids": list(PLATFORM_IDS.get(online.platform, ())),
            "redirect": online.redirect(), "codes": {"completed": online.completed_code, "aborted": online.aborted_code,
                                                     "screened_out": online.screened_out_code}}


def _sri(data: bytes) -> str:
    """A Subresource Integrity value: the browser runs the file only if it has these bytes."""
    return "sha384-" + base64.b64encode(hashlib.sha384(data).digest()).decode()


def _write_export(protocol, stim, out, planned, *, files, put, observer, jatos, made, testing: bool) -> None:
    with new_folder(out) as tmp:
        index, clips = _clips(stim, protocol)
        put(tmp, "clips.bin", clips)
        designs = {"sessions": {k: [t.as_dict() for t in trials] for k, (_, trials) in planned.items()},
                   "seeds": {k: seed for k, (seed, _) in planned.items()}}
        put(tmp, "designs.json", json.dumps(designs, separators=(",", ":")).encode())
        own = _own_trial_lists(tmp, designs)
        if observer is not None:
            put(tmp, "autopilot.json", json.dumps({"sessions": _autopilot(stim, protocol, observer, planned),
                                                   "space_after_s": Autopilot.SPACE_AFTER_S},
                                                  separators=(",", ":")).encode())
        study = _study(protocol, stim, planned, index, files=dict(files, sessions=own), testing=testing)
        _page(tmp, protocol, study)
        _check_download(page_download_bytes(tmp))
        if jatos:
            archive = jatos_archive(tmp, protocol.study.name, out)
            made(archive)
        out.with_name(out.name + ".jzip").unlink(missing_ok=True)
    if jatos:
        os.replace(archive, out.with_name(out.name + ".jzip"))


def page_download_bytes(folder: Path) -> int:
    """What a participant's page of the export in `folder` downloads at most: the clips, study.json
    and the longest trial list (bytes)."""
    study = json.loads((folder / "study.json").read_text())
    files = study["files"]
    return (files["clips"]["bytes"] + (folder / "study.json").stat().st_size
            + max(f["bytes"] for f in files["sessions"].values()))


def _check_download(size: int) -> None:
    """ExportError where what a participant's page downloads (`size` bytes) is over DOWNLOAD_BUDGET_BYTES."""
    if size > DOWNLOAD_BUDGET_BYTES:
        raise ExportError(f"a participant's page would download {size / 1e6:.1f} MB (the clips every trial can "
                          f"show, study.json and its trial list), over its budget of "
                          f"{DOWNLOAD_BUDGET_BYTES / 1e6:g} MB (about {DOWNLOAD_BUDGET_BYTES * 8 / 10e6:.0f} s on a "
                          "10 Mbit/s line): fewer targets or levels in the protocol's [stimuli]")


def _own_trial_lists(tmp: Path, designs: dict) -> dict:
    """Each participant's page downloads its own trial list only: the lists written under sessions/,
    and {key: {name, sha256, bytes}}. A trial whose level the page chooses (m null: the adaptive
    design) has no clip at its target's place (study.json's adaptive.target_clips has one per level)
    and carries the session seed's low 32 bits its chooser starts from."""
    # each participant's page downloads its own trial list only
    (tmp / "sessions").mkdir()
    own = {}
    for key, trials in designs["sessions"].items():
        name = f"sessions/{key.replace('/', '_')}-{hashlib.sha256(key.encode()).hexdigest()[:8]}.json"
        chooser = {"adaptive_seed": designs["seeds"][key] & 0xFFFFFFFF}
        # each trial names the clips it shows, so the page holds no rule for naming them
        shown = [dict(t, clips={"alone": clip_key(t["target"], None),
                                "search": [None if w == t["target"] and t["m"] is None else
                                           clip_key(w, t["m"] if w == t["target"] else 0.0) for w in t["positions"]]},
                      **(chooser if t["m"] is None else {}))
                 for t in trials]
        data = json.dumps(shown, separators=(",", ":")).encode()
        (tmp / name).write_bytes(data)
        own[key] = {"name": name, "sha256": hashlib.sha256(data).hexdigest(), "bytes": len(data)}
    return own


def _study(protocol, stim, planned: dict, index: dict, *, files: dict, testing: bool) -> dict:
    """study.json: what the page runs, and what the results must have been made with (its export_id)."""
    d, lang = protocol.display, protocol.display.language
    parents = stim.parents
    sidecar = session_sidecar(protocol, stim, 0, [], simulated=False)
    for k in ("Seed", "Design", "Simulated"):
        sidecar.pop(k)
    task = definition(protocol)
    # the participant's first screen says how long the study is, before anything is asked of them
    n_trials = len(next(iter(planned.values()))[1])
    minutes = max(1, math.ceil(60 * planned_length(protocol, n_trials)))
    task["strings"]["loading"] = (task["strings"].pop("length").format(minutes=minutes, trials=n_trials)
                                  + "\n\n" + task["strings"]["loading"])
    study = {
        "format": FORMAT, "study": protocol.study.name, "software": software(),
        "protocol": {"path": protocol.path, "sha256": protocol.sha256, "settings_sha256": protocol_hash(protocol)},
        "stimulus_set": {"path": str(stim.path), "manifest_sha256": stim.manifest_sha256()},
        "display_rate": stim.display_rate, "figures": protocol.figures,
        "trial": protocol.trial.model_dump(), "display": d.model_dump(),
        "monitor": {"viewing_distance_cm": protocol.monitor.viewing_distance_cm},
        "task": task, "language": lang,
        "bones": [[p, c] for c, p in enumerate(parents) if p >= 0],
        "clips": index, "files": files, "sidecar": sidecar,
        "online": _online(protocol.online), "testing": testing, "adaptive": _adaptive(protocol, stim),
    }
    # what the results must have been made with: the settings, the set, the trial lists, the clips
    study["export_id"] = hashlib.sha256(json.dumps(
        [study["protocol"]["settings_sha256"], study["stimulus_set"]["manifest_sha256"],
         files["designs"]["sha256"], files["clips"]["sha256"]]).encode()).hexdigest()
    return study


def _page(tmp: Path, protocol, study: dict) -> None:
    """study.json, the page and its scripts, each script sealed in index.html (Subresource Integrity)."""
    d, lang, task = protocol.display, protocol.display.language, study["task"]
    study_text = json.dumps(study, indent=1)
    (tmp / "study.json").write_text(study_text)
    (tmp / "jspsych").mkdir()
    _copy(JSPSYCH / "dist" / "index.browser.min.js", tmp / "jspsych" / "jspsych.js")
    _copy(JSPSYCH / "css" / "jspsych.css", tmp / "jspsych" / "jspsych.css")
    for name in SCRIPTS:
        _copy(WEB / name, tmp / name)
    sri = {name: _sri((tmp / name).read_bytes()) for name in ("jspsych/jspsych.js", "jspsych/jspsych.css") + SCRIPTS}
    bg = "#" + "".join(f"{round(255 * c):02x}" for c in d.background)
    (tmp / "index.html").write_text((WEB / "index.html").read_text().format(
        lang=lang, title=html.escape(protocol.study.name), background=bg, sri=sri,
        loading=html.escape(task["strings"]["loading"].format(percent=0)),
        broken=html.escape(task["strings"]["broken"]),
        study_sha256=hashlib.sha256(study_text.encode()).hexdigest()))


def jatos_archive(folder: Path, title: str, final: Path) -> Path:
    """The export in `folder` as a JATOS study archive (JATOS: Import study) for the export folder
    `final`: one component (index.html, not reloadable: a reload would start the session over) and a
    default batch. Written beside `final` under a temporary name, which is returned (the caller
    renames it to <final>.jzip)."""
    import uuid
    import zipfile
    folder, final = Path(folder), Path(final)
    name = final.name
    # uuids from the export's identity, so the same export imports as the same study
    seed = json.loads((folder / "study.json").read_text())["export_id"]
    ids = [str(uuid.UUID(hex=hashlib.sha256(f"{seed}/{k}".encode()).hexdigest()[:32], version=4)) for k in range(3)]
    study = {"version": "3", "data": {
        "uuid": ids[0], "title": title, "description": "Gait search task (export_online)", "groupStudy": False,
        "linearStudy": False, "allowPreview": False, "dirName": name, "comments": "", "jsonData": None,
        "endRedirectUrl": "", "studyEntryMsg": None,
        "componentList": [{"uuid": ids[1], "title": "gait search", "htmlFilePath": "index.html", "reloadable": False,
                           "active": True, "comments": "", "jsonData": None}],
        "batchList": [{"uuid": ids[2], "title": "Default", "active": True, "maxActiveMembers": None,
                       "maxTotalMembers": None, "maxTotalWorkers": None,
                       # the links a lab hands out (personal and general, single or multiple) and a test run
                       "allowedWorkerTypes": list(WORKER_TYPES),
                       "comments": None, "jsonData": None}]}}
    clear_leftovers(final.with_name(f"{name}.jzip"))  # a killed export's half-written archive
    tmp = final.with_name(f".{name}.jzip.partial-{os.getpid()}")
    try:
        with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as z:
            z.writestr(f"{name}.jas", json.dumps(study, indent=1))
            for f in sorted(p for p in folder.rglob("*") if p.is_file()):
                z.write(f, f"{name}/{f.relative_to(folder).as_posix()}")
            z.fp.flush()
            os.fsync(z.fp.fileno())
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return tmp


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="export_online", description="Export a protocol and its stimulus set as a "
                                 "static jsPsych experiment (JATOS-ready).")
    ap.add_argument("--protocol", default="protocols/paper.toml")
    ap.add_argument("--stimuli", help="stimulus set folder (default: the protocol's set, built if needed)")
    ap.add_argument("--out", required=True, help="the export folder")
    ap.add_argument("--subjects", default="01-40", help="planned subject labels: a range 01-40 and/or a list 03,07")
    ap.add_argument("--sessions", default="1", help="session labels, comma-separated (default 1)")
    ap.add_argument("--autopilot", action="store_true",
                    help="include the model observer's answers (tests, demos: ?autopilot=1 in the URL; "
                         "implies --testing)")
    ap.add_argument("--testing", action="store_true",
                    help="an export for tests and demos: the page takes ?autopilot= and ?speed=, and every session "
                         "from it is simulated (never a person's data)")
    ap.add_argument("--observer", choices=OBSERVERS, default="template")
    ap.add_argument("--observer-params", help="TOML file of observer parameters (with --autopilot)")
    ap.add_argument("--jatos", action="store_true", help="also write <out>.jzip, a JATOS study archive (Import study)")
    ap.add_argument("--force", action="store_true", help="replace an existing export folder")
    ap.add_argument("--long-session", action="store_true",
                    help="export a design planned past 3 hours at the protocol's timing, which is refused without it")
    args = ap.parse_args(argv)
    from ..run_session_cli import stimulus_set_for
    handle_signals()
    try:
        subjects = subject_labels(args.subjects)
        sessions = [validate_label("session", s.strip()) for s in args.sessions.split(",") if s.strip()]
        protocol = load_protocol(args.protocol)
        stim = stimulus_set_for(protocol, args.stimuli)
        observer = load_params(args.observer_params, args.observer) if args.autopilot else None
        out = export(protocol, stim, Path(args.out), subjects, sessions=sessions, observer=observer, force=args.force,
                     jatos=args.jatos,
                     testing=args.testing, long_ok=args.long_session)
        archive = out.with_name(out.name + ".jzip") if args.jatos else None
    except KeyboardInterrupt as err:
        return interrupted(err, f"{args.out} is as it was (an export is written whole, then put in place)")
    except (CommandError, ValueError, OSError) as err:
        return report(err, where=args.out)
    size = sum(p.stat().st_size for p in out.rglob("*") if p.is_file())
    print(f"exported {len(subjects)} subjects x {len(sessions)} sessions to {out} ({size / 1e6:.1f} MB; a "
          f"participant's page downloads {page_download_bytes(out) / 1e6:.1f} MB, its budget "
          f"{DOWNLOAD_BUDGET_BYTES / 1e6:g} MB)"
          f"{' with the model observer answers (autopilot)' if observer is not None else ''}")
    if archive is not None:
        print(f"JATOS study archive: {archive} (JATOS: Study > Import; link participants with ?subject=<label>)")
    print(f"try it: python -m http.server --bind 127.0.0.1 --directory {out} 8000, then open "
          f"{try_url(protocol, subjects[0])}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
