"""A recording as the official MCAP reader (PyPI's `mcap`) sees it, for
tests/tests/recording_metadata.rs.

Usage: python metadata.py FILE.mcap
Prints one JSON object: every metadata record (found through the summary's metadata index,
as a seeking reader finds it), the number of metadata index entries, and per topic its
schema (name, encoding, the schema's bytes in base64), message count, first and last log
time, and its last message's bytes in base64 (for mcap_support/decode.js).
"""

import base64
import json
import sys

from mcap.reader import make_reader


def main() -> None:
    with open(sys.argv[1], "rb") as f:
        reader = make_reader(f)
        records = [{"name": m.name, "metadata": dict(m.metadata)} for m in reader.iter_metadata()]
        summary = reader.get_summary()
        indexes = len(summary.metadata_indexes) if summary is not None else 0
        topics = {}
        for schema, channel, message in reader.iter_messages(log_time_order=True):
            t = topics.setdefault(
                channel.topic,
                {
                    "schema": schema.name if schema else "",
                    "schema_encoding": schema.encoding if schema else "",
                    "schema_data": base64.b64encode(schema.data).decode() if schema else "",
                    "encoding": channel.message_encoding,
                    "count": 0,
                    "first_log_time": message.log_time,
                },
            )
            t["count"] += 1
            t["last_log_time"] = message.log_time
            t["last"] = base64.b64encode(message.data).decode()
    print(json.dumps({"records": records, "indexes": indexes, "topics": topics}))


if __name__ == "__main__":
    main()
