"""Stimulus sets: a protocol and sample walks in, precomputed looping stick-figure walks out.

The experiment never computes motion while a participant waits: everything it shows comes from
the files this package writes (format: :mod:`stimuli.store`). The names below are loaded when first
used (PEP 562), so that reading a set does not load the synthesis that builds one.
"""
from __future__ import annotations

from core.lazy import exports

# name -> the submodule that defines it
_WHERE = {
    "BuildError": "build", "build_set": "build", "default_set_path": "build", "walks_from_dataset": "sample",
    "walks_from_folder": "sample", "Protocol": "protocol", "ProtocolError": "protocol", "load_protocol": "protocol",
    "StimulusSet": "store", "StimulusSetError": "store", "load": "store",
}

__all__, __getattr__, __dir__ = exports(__name__, _WHERE)
