"""pandas DataFrames of apf's results, for notebooks and scripts (pandas is optional: only this needs it)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any


def dataframe(rows: Sequence[dict[str, Any]]):
    """A pandas DataFrame of plain rows; a clear error when pandas is not installed."""
    try:
        import pandas
    except ImportError:  # pragma: no cover - depends on the installation
        raise ImportError(
            "to_dataframe() needs pandas: pip install pandas (or, from the apf folder, pip install -e '.[test]')"
        ) from None
    return pandas.DataFrame(list(rows))
