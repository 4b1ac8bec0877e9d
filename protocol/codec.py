"""The FAP frame codec (SPEC.md §4-5): sans-I/O Encoder and Decoder. DRAFT: bodies landing next."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from protocol.errors import ProtocolError
from protocol.messages import LOW_LEVEL_FAPS, Message


@dataclass(frozen=True)
class StreamConfig:
    """Stream parameters, announced in the hello."""

    fps: float = 25.0
    fap_quant: int = 1
    faps: tuple[int, ...] = LOW_LEVEL_FAPS
    intra_interval: int = 50
    frames_per_message: int = 1
    clamp: bool = False


@dataclass(frozen=True)
class Frame:
    """A decoded frame: values where mask (0 elsewhere), held = every FAP's latest value."""

    index: int
    time: float
    values: np.ndarray
    mask: np.ndarray
    held: np.ndarray
    intra: bool


@dataclass(frozen=True)
class Control:
    message: Message


@dataclass(frozen=True)
class Loss:
    expected_seq: int
    got_seq: int
    messages_lost: int


@dataclass(frozen=True)
class Resynced:
    index: int
    frames_lost: int


class Encoder:
    def __init__(self, config: StreamConfig) -> None:
        raise NotImplementedError("landing")


class Decoder:
    def __init__(self, versions: tuple[int, ...] = (1,)) -> None:
        raise NotImplementedError("landing")
