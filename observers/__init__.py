"""Model observers: what a participant sees of a stimulus set, and how a modelled participant
chooses among the figures and how long it takes. Reads stimulus sets only (below `experiment/`, so
the experiment's scripted participant and `simulate` share one model)."""
from .models import OBSERVERS, PREDICTS, Observer, ObserverParams, load_params, respond
from .participant import ModelParticipant

__all__ = ["OBSERVERS", "PREDICTS", "ModelParticipant", "Observer", "ObserverParams", "load_params", "respond"]
