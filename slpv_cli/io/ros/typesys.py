"""Message definitions → rosbags typestores, for every reader.

A topic is decoded with its log's own definition (ROS 1 connection header, ROS 2 sqlite
``message_definitions``, MCAP schema: ``ros2msg``, ``ros2idl`` or a bundle of IDL files), else
(none, or one that does not decode the first message or, ROS 1, does not match its md5) the
default typestore (ROS 1: ROS1_NOETIC, ROS 2: ROS2_FOXY, then LATEST); `Types.choose` says
which one and why in a note.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property
from typing import Any, cast

from slpv_cli.io.ros.fields import Fielddefs, short_list

IDL_SEPARATOR = "=" * 80 + "\n"


@dataclass
class Decoder:
    """One topic's message type in one typestore."""

    store: Any  # rosbags Typestore
    msgtype: str
    source: str
    ros1: bool

    def decode(self, raw: bytes | memoryview) -> object:
        if self.ros1:
            return self.store.deserialize_ros1(raw, self.msgtype)
        return self.store.deserialize_cdr(raw, self.msgtype)

    @property
    def fielddefs(self) -> Fielddefs:
        return cast(Fielddefs, self.store.fielddefs)


@dataclass
class Topic:
    """A topic of the container (its connections merged)."""

    name: str
    msgtype: str
    count: int
    msgdef: Any = None  # rosbags MessageDefinition (the first non-empty one) or None
    digest: str = ""
    problem: str | None = None  # cannot be decoded at all (e.g. unknown serialization format)
    notes: list[str] = field(default_factory=list)
    json: bool = False  # JSON messages (MCAP), decoded by `mcap_json`


class Types:
    """Typestores built from the bag's definitions, with the default typestore as fallback."""

    def __init__(self, ros1: bool) -> None:
        from rosbags.typesys import Stores, get_typestore

        self.ros1 = ros1
        self._get, self._stores = get_typestore, Stores  # (rosbags.typesys: imported on use)
        self.default_name = "ROS1_NOETIC" if ros1 else "ROS2_FOXY"
        self._shared: Any = get_typestore(Stores.EMPTY)
        self._embedded: dict[tuple[str, str], Any] = {}
        self.defaulted: set[str] = set()  # topics without a definition of their own

    def defaulted_note(self) -> str | None:
        names = short_list(sorted(self.defaulted), 6)
        note = f"no message definitions in the bag for {names}: decoded with the default "
        return f"{note}{self.default_name} typestore" if self.defaulted else None

    @cached_property
    def default(self) -> Any:
        return self._get(self._stores.ROS1_NOETIC if self.ros1 else self._stores.ROS2_FOXY)

    @cached_property
    def latest(self) -> Any:
        return self._get(self._stores.LATEST)

    def embedded(self, msgtype: str, msgdef: Any) -> Any:
        """A typestore holding the bag's definition of `msgtype`, or an error string."""
        if (key := (msgtype, msgdef.data)) not in self._embedded:
            self._embedded[key] = self._build(msgtype, msgdef)
        return self._embedded[key]

    def _build(self, msgtype: str, msgdef: Any) -> Any:
        """`embedded`, from ``.msg`` text (with its dependencies, as rosbag2 and ROS 1 write them)
        or IDL (one file, or rosbag2's bundle of ``IDL: name`` sections)."""
        from rosbags.interfaces import MessageDefinitionFormat
        from rosbags.typesys import get_types_from_idl, get_types_from_msg

        text = msgdef.data
        typs: dict[str, Any] = {}
        try:
            if msgdef.format == MessageDefinitionFormat.MSG:
                typs.update(get_types_from_msg(text, msgtype))
            elif not text.startswith(f"{IDL_SEPARATOR}IDL: "):
                typs.update(get_types_from_idl(text))
            else:
                for part in text.split(IDL_SEPARATOR)[1:]:
                    typs.update(get_types_from_idl(part.split("\n", 1)[1]))
        except Exception as err:  # rosbags parse errors of all kinds
            first = str(err).strip().splitlines()[0][:120] if str(err).strip() else ""
            return f"cannot parse the bag's definition ({type(err).__name__}: {first})"
        if msgtype not in typs:
            return f"the bag's definition does not define {msgtype}"
        target = self._shared  # one store for every topic, unless their definitions conflict
        while True:
            try:
                target.register(typs)
                target.get_msgdef(msgtype)
                return target
            except Exception as err:  # conflicting or incomplete definitions
                if target is not self._shared:
                    return f"the bag's definition is incomplete ({type(err).__name__}: {err})"
                target = self._get(self._stores.EMPTY)

    def _usable(self, store: Any, msgtype: str) -> bool:
        try:  # (KeyError: not in store.fielddefs)
            store.get_msgdef(msgtype)
        except Exception:
            return False
        return True

    def candidates(
        self, topic: Topic, fallback: bool = True
    ) -> tuple[list[Decoder], list[str], bool]:
        """Decoders to try in order, why the bag's own definition is not usable (or suspect),
        and whether the bag has a definition at all. Without `fallback` the default typestore
        (slow to build) is left out when the bag's own definition is usable."""
        msgtype, ros1 = topic.msgtype, self.ros1
        out: list[Decoder] = []
        why: list[str] = []
        has_def = topic.msgdef is not None and bool(topic.msgdef.data.strip())
        if has_def:
            emb = self.embedded(msgtype, topic.msgdef)
            if not isinstance(emb, str):
                out.append(Decoder(emb, msgtype, "the bag's definition", ros1))
            elif "\n---" in topic.msgdef.data:
                why.append(emb + " (a service or action definition with '---' sections)")
            else:
                why.append(emb)
        elif topic.msgdef is not None and ros1:
            why.append("the bag's message definition is empty")
        default = None
        if fallback or not out or (ros1 and topic.digest):
            if self._usable(self.default, msgtype):
                source = f"the default {self.default_name} definition"
                default = Decoder(self.default, msgtype, source, ros1)
            elif not ros1 and self._usable(self.latest, msgtype):
                default = Decoder(self.latest, msgtype, "the default ROS2 LATEST definition", ros1)
        if out and ros1 and topic.digest and ros1_md5(out[0].store, msgtype) != topic.digest:
            why.append(f"the bag's definition does not match its md5 {topic.digest}")
            if default is not None and ros1_md5(default.store, msgtype) == topic.digest:
                out, default = [default], out[0]
        if default is not None:
            out.append(default)
        elif not out:
            why.append(f"the default {self.default_name} typestore does not know {msgtype}")
        return out, why, has_def

    def choose(self, topic: Topic, first: bytes | None) -> tuple[Decoder | None, str | None]:
        """The first candidate that decodes the topic's first message (without a message: the
        first candidate), with a note when the bag's own definition was not usable. The
        default typestore is built only when the bag's definition is missing or fails."""
        cands, why, has_def = self.candidates(topic, fallback=False)
        tried: list[str] = []
        for fallback in (False, True):
            if fallback:
                more, why_more, _ = self.candidates(topic)
                cands = [d for d in more if d.source not in tried]
                why += [w for w in why_more if w not in why]
            for dec in cands:
                tried.append(dec.source)
                if first is not None:
                    try:
                        dec.decode(first)
                    except Exception as err:
                        msg = str(err).strip().splitlines()[0][:120] if str(err).strip() else ""
                        why.append(f"{dec.source} does not decode the first message ({msg})")
                        continue
                if why:
                    return dec, f"decoded with {dec.source} ({'; '.join(why)})"
                if not has_def:
                    self.defaulted.add(topic.name)
                return dec, None
        if not why:
            why.append(f"no definition of {topic.msgtype}")
        return None, "cannot be decoded: " + "; ".join(why)


def ros1_md5(store: Any, msgtype: str) -> str:
    try:
        return str(store.generate_msgdef(msgtype)[1])
    except Exception:
        return ""
