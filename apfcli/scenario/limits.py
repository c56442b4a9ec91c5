"""Bounds on the input apf accepts, in one place (docs/scenario-format.md, "Limits").

| limit | value | why |
|---|---|---|
| ``MAX_FILE_BYTES`` | 5 000 000 bytes | a scenario file is read with this byte bound, whatever the file type |
| ``MAX_EXPANDED_NODES`` | 200 000 | YAML nodes after expanding aliases (alias bombs) |
"""

from __future__ import annotations

MAX_FILE_BYTES = 5_000_000
MAX_EXPANDED_NODES = 200_000
