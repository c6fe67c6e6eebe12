"""The results folder as a BIDS dataset: its description, README and task files, made once, and the checks before a
session starts in it (whose study it is, a label too like another)."""
from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

from core.atomic import write_json, write_text
from core.provenance import software
from core.trial_schema import BIDS_VERSION, TASK, column_sidecar, session_paths

from .locks import LOCKS
from .participants import _describe_participant_columns, _read_participants
from .record_errors import RecordError

_README = """# {name}: gait search sessions

Sessions of the gait search task (Nakamura & Morishima, exaggerated gait), written by
gait-exaggeration {version} (run_session, or simulate for model observers). One row per trial in
sub-<label>/ses-<label>/beh/*_task-gaitsearch_beh.tsv; the columns are described in
task-gaitsearch_beh.json; each session's design, protocol, stimulus set and runs are in its own
.json sidecar. participants.tsv says which participants are model observers. Analyse with
`analyze <this folder>` (the report goes to derivatives/analysis/).
"""


TASK_DESCRIPTION = ("Gait search (Nakamura & Morishima): a target walker is shown alone as a stick figure, then six "
                    "walkers at once: the target at an exaggeration level m and five other walkers. The participant "
                    "clicks the figure that is the same person; the reaction time to the click on the target is "
                    "recorded.")


@dataclass(frozen=True)
class DatasetSource:
    """What a results dataset is of: the study, the participant's instructions, the stimulus set."""

    study: str
    instructions: str
    stimulus_set: str
    manifest_sha256: str

    @classmethod
    def of(cls, protocol, stim) -> "DatasetSource":
        from .task import strings
        return cls(protocol.study.name, strings(protocol)["instructions"], str(stim.path), stim.manifest_sha256())


# the files that make a folder one of this project's other kinds: never a results folder
OTHER_KINDS = (("manifest.json", "gait-stimuli/", "a stimulus set (build_stimuli)"),
               ("study.json", "gait-online/", "an online study's export (export_online)"))


def check_study(results: Path, study: str) -> None:
    """RecordError where `results` is already the dataset of another study (its description's Name),
    is a stimulus set or an online export, or has a description that is not JSON (named by file and
    line); called before a writer makes anything there, its lock files included."""
    results = Path(results)
    for marker, prefix, kind in OTHER_KINDS:
        try:
            fmt = json.loads((results / marker).read_text()).get("format", "")
        except (OSError, ValueError, AttributeError):
            continue
        if isinstance(fmt, str) and fmt.startswith(prefix):
            raise RecordError(f"{results} is {kind} ({results / marker}), not a results folder: a session recorded "
                              "there would be lost when it is built or exported again; give --results a folder of "
                              "its own")
    description = results / "dataset_description.json"
    if not description.exists():
        return
    try:
        name = json.loads(description.read_text()).get("Name")
    except json.JSONDecodeError as err:
        raise RecordError(f"{description}:{err.lineno}: not valid JSON ({err.msg}, column {err.colno}); it says "
                          "which study this results folder holds: correct it (or move it away) and run again") from None
    except (OSError, ValueError, AttributeError):
        name = None
    if isinstance(name, str) and name and name != study:
        raise RecordError(f"{results} is the dataset of the study {name!r} ({description}); this protocol's study is "
                          f"{study!r}: give this study its own --results folder (analyze cannot pool the two)")


def alike_participant(results: Path, subject: str) -> str | None:
    """The existing participant whose label differs from `subject` only by case or leading zeros
    (sub-01 for 1, sub-AB for ab), None where there is none or `subject` itself exists."""
    folders = [p.name.removeprefix("sub-") for p in Path(results).glob("sub-*") if p.is_dir()]
    if subject in folders:
        return None
    key = lambda label: (label.lstrip("0") or "0").lower()
    return next((f for f in sorted(folders) if key(f) == key(subject)), None)


def check_before_start(results: Path, study: str, subject: str, session: str, *, resume: bool = False,
                       alike: bool = False) -> None:
    """What a results folder says before a session's set is built or its display opened: another
    study's, another kind of folder (:func:`check_study`), a label that looks like an existing
    participant's (refused unless `alike`: on a case-insensitive disk the two would share a folder),
    and --resume with no session to resume. RecordError saying what to give."""
    results = Path(results)
    check_study(results, study)
    other = alike_participant(results, subject)
    if other is not None and not alike:
        raise RecordError(f"--subject {subject} looks like the existing participant sub-{other} "
                          f"({results / f'sub-{other}'}): "
                          f"give --subject {other} to record them, or --alike-label to record a new participant "
                          f"labelled {subject}")
    tsv, _ = session_paths(results, subject, session)
    if resume and not tsv.exists():
        raise RecordError(f"nothing to resume: there is no session {session} of sub-{subject} in {results} ({tsv}); "
                          "run the same command without --resume to start it")


def prepare_dataset(results: Path, source: DatasetSource) -> None:
    """Make `results` a BIDS raw dataset: its description (Name: the protocol's study, the stimulus
    set as its source), README, participants.json and the inherited task sidecar (task description,
    the participant's instructions, the column descriptions). Existing description and README are
    kept (the lab may have filled in authors, licence, ethics); the task sidecar is rewritten."""
    results = Path(results)
    _read_participants(results)  # a participants.tsv that cannot be kept as it is stops us before anything is written
    check_study(results, source.study)
    results.mkdir(parents=True, exist_ok=True)
    sw = software()
    description = results / "dataset_description.json"
    if not description.exists():
        write_json(description, {
            "Name": source.study, "BIDSVersion": BIDS_VERSION, "DatasetType": "raw",
            "GeneratedBy": [{"Name": sw["Name"], "Version": sw["Version"],
                             "Description": f"code SHA-256 {sw['CodeSHA256']}"}],
            "SourceDatasets": [{"URL": Path(source.stimulus_set).resolve().as_uri(),
                                "Version": f"stimulus manifest SHA-256 {source.manifest_sha256}"}]})
    if not (results / "README").exists():
        write_text(results / "README", _README.format(name=source.study, version=sw["Version"]))
    write_json(results / f"task-{TASK}_beh.json", {
        "TaskName": TASK, "TaskDescription": TASK_DESCRIPTION,
        "Instructions": source.instructions, **column_sidecar()})
    _describe_participant_columns(results)
    if not (results / ".bidsignore").exists():
        # the copies run_session --force keeps of a replaced session, and the writers' lock files
        write_text(results / ".bidsignore", f"*.bak-*\n{LOCKS}/\n")
