#!/usr/bin/env python3
"""Reads an atp recording with the official MCAP reader (PyPI `mcap`), streaming and non-seeking, so a
file cut short by a crash still yields every complete chunk before the cut.

usage: read_mcap.py RUN.mcap
prints one JSON object: {"messages": N, "md_out": M, "by_topic": {topic: count}, "complete": bool,
"error": str or null}. "complete" means the footer was read; "error" is the exception that stopped the
reader at a truncated or corrupt tail (the counts are those read before it).
Exit 0 when the file could be opened and its header read, 1 otherwise.
"""
import json
import sys

from mcap.records import Channel, Footer, Message
from mcap.stream_reader import StreamReader


def main() -> int:
    if len(sys.argv) != 2:
        print(__doc__, file=sys.stderr)
        return 2
    topics = {}
    by_topic = {}
    messages = 0
    complete = False
    error = None
    with open(sys.argv[1], "rb") as f:
        try:
            for record in StreamReader(f, validate_crcs=True).records:
                if isinstance(record, Channel):
                    topics[record.id] = (record.topic, record.message_encoding)
                elif isinstance(record, Message):
                    topic, encoding = topics.get(record.channel_id, ("?", "?"))
                    if encoding != "bincode":
                        continue  # the JSON copies of diag/* for Foxglove
                    messages += 1
                    by_topic[topic] = by_topic.get(topic, 0) + 1
                elif isinstance(record, Footer):
                    complete = True
        except Exception as e:  # a truncated tail: keep what was read
            error = f"{type(e).__name__}: {e}"
            if messages == 0 and not topics:
                print(json.dumps({"error": error}))
                return 1
    print(json.dumps({
        "messages": messages,
        "md_out": by_topic.get("md_out", 0),
        "by_topic": by_topic,
        "complete": complete,
        "error": error,
    }))
    return 0


if __name__ == "__main__":
    sys.exit(main())
