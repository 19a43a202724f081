"""A recording's metadata records, read with the official MCAP reader (PyPI's `mcap`), for
tests/tests/recording_metadata.rs.

Usage: python metadata.py FILE.mcap
Prints one JSON object: every metadata record (found through the summary's metadata index,
as a seeking reader finds it) and the number of metadata index entries.
"""

import json
import sys

from mcap.reader import make_reader


def main() -> None:
    with open(sys.argv[1], "rb") as f:
        reader = make_reader(f)
        records = [{"name": m.name, "metadata": dict(m.metadata)} for m in reader.iter_metadata()]
        summary = reader.get_summary()
        indexes = len(summary.metadata_indexes) if summary is not None else 0
    print(json.dumps({"records": records, "indexes": indexes}))


if __name__ == "__main__":
    main()
