"""The ground floor every package stands on: running a command and its one-line error
(core.commands), writing a file or a folder whole or not at all (core.atomic), the trial records'
contract (core.trial_schema) and the software's own name and version (core.provenance). It imports
no other package of the project."""
