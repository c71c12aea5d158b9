"""Write the golden vectors: ``python -m protocol.vectors [--out DIR]``."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from protocol.codec import decode_envelope, encode
from protocol.jsonform import message_to_json
from protocol.vectors import VECTOR_DIR, compat_examples, examples, refused_examples


def _write_json(path: Path, doc: object) -> None:
    path.write_text(json.dumps(doc, indent=1, allow_nan=False) + "\n")


def main() -> int:
    """Regenerate every vector file in ``--out`` (default: this package's folder)."""
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--out", type=Path, default=VECTOR_DIR)
    out: Path = parser.parse_args().out
    out.mkdir(parents=True, exist_ok=True)
    for old in list(out.glob("*.bin")) + list(out.glob("*.json")):
        old.unlink()
    written = 0
    for name, (message, envelope) in examples().items():
        data = encode(message, **envelope)
        (out / f"{name}.bin").write_bytes(data)
        _write_json(out / f"{name}.json", message_to_json(*decode_envelope(data)))
        written += 1
    for name, (data, _) in compat_examples().items():
        (out / f"{name}.bin").write_bytes(data)
        _write_json(out / f"{name}.json", message_to_json(*decode_envelope(data)))
        written += 1
    for name, (data, error, field) in refused_examples().items():
        (out / f"{name}.bin").write_bytes(data)
        _write_json(out / f"{name}.json", {"error": error, "field": field})
        written += 1
    print(f"wrote {written} vectors to {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
