"""Stimulus sets: a protocol and sample walks in, precomputed looping stick-figure walks out.

The experiment never computes motion while a participant waits: everything it shows comes from
the files this package writes (format: :mod:`stimuli.store`).
"""
from .build import BuildError, build_set, default_set_path, walks_from_dataset, walks_from_folder
from .protocol import Protocol, ProtocolError, load_protocol
from .store import StimulusSet, StimulusSetError, load

__all__ = ["BuildError", "Protocol", "ProtocolError", "StimulusSet", "StimulusSetError", "build_set",
           "default_set_path", "load", "load_protocol", "walks_from_dataset", "walks_from_folder"]
