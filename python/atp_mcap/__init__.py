"""Reads AtP recordings (`run.mcap`, written by `atp run` / `atp record`).

    import atp_mcap
    for m in atp_mcap.read("out/run.mcap"):
        m.topic, m.step, m.time, m.body      # body: a dataclass with numpy arrays (bincode channels)

    rec = atp_mcap.Recording("out/run.mcap")  # everything at once: messages, metadata, attachments, scene
    atp_mcap.summary("out/run.mcap")          # the JSON object `atp summary out/run.mcap` prints

Every channel is read: the bincode channels (`setup/*`, `coarse`, `md_bc`, `md_out`, `correction`,
`diag/<role>`, `ctl/done`) decode into the dataclasses of `layout.json` (generated from the Rust schemas:
field names and order as in `schemas/src/messages.rs`, flat `[site][component]` arrays); the JSON channels
(`diag/<role>.json`, and the Foxglove `viz/*` SceneUpdates with `output.viz_every`) yield their parsed
object as body, with `step` from it (a SceneUpdate: its entities' metadata) and `time` None.

The file is read front to back (the official `mcap` stream reader, CRCs checked), so a recording cut
short by a crash yields every message before the cut, then raises the reader's error.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from typing import Any, Dict, Iterator, List, Optional

from mcap.records import Attachment, Channel, Footer, Message as _McapMessage, Metadata
from mcap.stream_reader import StreamReader

from .codec import LAYOUT, Codec, DecodeError, load_layout

__all__ = ["read", "Recording", "Message", "summary", "Codec", "DecodeError", "LAYOUT", "load_layout"]

_CODEC: Optional[Codec] = None


def _codec() -> Codec:
    global _CODEC
    if _CODEC is None:
        _CODEC = Codec()
    return _CODEC


@dataclass
class Message:
    """One recorded message."""

    topic: str
    """The channel's topic, e.g. `md_out`, `diag/md`, `diag/md.json`."""
    step: int
    """Particle step of the envelope (0 for setup messages)."""
    time: Optional[float]
    """Simulation time of the envelope, the scene's time unit (None on JSON channels)."""
    sender: str
    """Sending role (`continuum`, `md`, `bridge`, `record`, `supervisor`)."""
    body: Any
    """The decoded body: a dataclass of the layout (bincode channels) or a dict (JSON channels)."""
    encoding: str
    """The channel's message encoding, `bincode` or `json`."""
    log_time: int
    """The recorder's receive time, ns since the epoch."""
    run_id: str = ""
    """The envelope's run id (bincode channels)."""


def _records(path) -> Iterator[Any]:
    with open(path, "rb") as f:
        yield from StreamReader(f, validate_crcs=True).records


def read(path) -> Iterator[Message]:
    """Yields every message of every channel of the recording at `path`, in file order."""
    codec = _codec()
    channels: Dict[int, Channel] = {}
    for r in _records(path):
        if isinstance(r, Channel):
            channels[r.id] = r
        elif isinstance(r, _McapMessage):
            ch = channels.get(r.channel_id)
            if ch is None:
                raise DecodeError(f"message on unknown channel {r.channel_id}")
            yield _decode(codec, ch, r)


def _decode(codec: Codec, ch: Channel, r: _McapMessage) -> Message:
    if ch.message_encoding == "bincode":
        env, body = codec.decode(ch.topic, r.data)
        return Message(
            topic=ch.topic,
            step=env.step,
            time=env.time,
            sender=env.sender.lower(),
            body=body,
            encoding="bincode",
            log_time=r.log_time,
            run_id=env.run_id,
        )
    if ch.message_encoding == "json":
        body = json.loads(r.data)
        step = body.get("step")
        if step is None:  # a foxglove.SceneUpdate (viz/*): the step is in its entities' metadata
            meta = (body.get("entities") or [{}])[0].get("metadata", [])
            step = next((m["value"] for m in meta if m.get("key") == "step"), 0)
        return Message(
            topic=ch.topic,
            step=int(step),
            time=None,
            sender=str(body.get("role", "")),
            body=body,
            encoding="json",
            log_time=r.log_time,
        )
    raise DecodeError(f"channel {ch.topic}: message encoding {ch.message_encoding!r} is not read here")


class Recording:
    """A whole recording in memory: `messages` (every channel, file order), `metadata` (by record name,
    e.g. `metadata["atp"]["run_id"]`), `attachments` (name → bytes), `scene` (the resolved scene text),
    `complete` (the footer was read)."""

    def __init__(self, path):
        codec = _codec()
        self.path = str(path)
        self.messages: List[Message] = []
        self.metadata: Dict[str, Dict[str, str]] = {}
        self.attachments: Dict[str, bytes] = {}
        self.complete = False
        channels: Dict[int, Channel] = {}
        for r in _records(path):
            if isinstance(r, Channel):
                channels[r.id] = r
            elif isinstance(r, _McapMessage):
                ch = channels.get(r.channel_id)
                if ch is None:
                    raise DecodeError(f"message on unknown channel {r.channel_id}")
                self.messages.append(_decode(codec, ch, r))
            elif isinstance(r, Metadata):
                self.metadata[r.name] = dict(r.metadata)
            elif isinstance(r, Attachment):
                self.attachments[r.name] = bytes(r.data)
            elif isinstance(r, Footer):
                self.complete = True

    @property
    def run_id(self) -> Optional[str]:
        return self.metadata.get("atp", {}).get("run_id")

    @property
    def scene(self) -> Optional[str]:
        b = self.attachments.get("scene.toml")
        return None if b is None else b.decode("utf-8", errors="replace")

    def topic(self, topic: str) -> List[Message]:
        """The messages of one topic, in file order."""
        return [m for m in self.messages if m.topic == topic]

    def by_step(self, topic: str) -> Dict[int, Any]:
        """Bodies of one topic by envelope step (the last one of a step wins, as in `atp summary`)."""
        out: Dict[int, Any] = {}
        for m in self.messages:
            if m.topic == topic:
                out[m.step] = m.body
        return dict(sorted(out.items()))


def summary(path, reference=None) -> dict:
    """The summary of a recording: the JSON object `atp summary PATH [--reference DIR]` prints (parsed).
    `reference` is the reference run's recording (a path to its run.mcap) or a `Recording`."""
    from ._summary import summary as _summary

    rec = path if isinstance(path, Recording) else Recording(path)
    ref = None
    if reference is not None:
        ref = reference if isinstance(reference, Recording) else Recording(reference)
    return _summary(rec, ref)
