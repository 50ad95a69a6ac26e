"""The wire and the shared contracts: law model, results, rig configuration. Imports no other lgpc package."""

from protocol.constants import (
    GUARD_MIN_TICKS,
    HARMONIC_FREQUENCIES_HZ,
    MORLET_CENTRE_FREQUENCIES_HZ,
    N_SENSORS,
    N_VALVE_LINES,
    SAMPLE_RATE_HZ,
    strouhal,
)
from protocol.inputs import InputBinding, InputKind, parse_input
from protocol.law import OPCODE, OPERATOR_ARITY, OPERATOR_NAMES, LawSpec
from protocol.results import EvaluationResult, TimingStats
from protocol.rig import AuxiliaryChannel, QSource, RigConfig, SensorChannel
from protocol.version import SOFTWARE_VERSION

__all__ = [
    "GUARD_MIN_TICKS",
    "HARMONIC_FREQUENCIES_HZ",
    "MORLET_CENTRE_FREQUENCIES_HZ",
    "N_SENSORS",
    "N_VALVE_LINES",
    "OPCODE",
    "OPERATOR_ARITY",
    "OPERATOR_NAMES",
    "SAMPLE_RATE_HZ",
    "SOFTWARE_VERSION",
    "AuxiliaryChannel",
    "EvaluationResult",
    "InputBinding",
    "InputKind",
    "LawSpec",
    "QSource",
    "RigConfig",
    "SensorChannel",
    "TimingStats",
    "parse_input",
    "strouhal",
]
