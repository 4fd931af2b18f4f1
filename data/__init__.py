"""lim.data: the SQLite store of trials, signals, screenings, decisions and models.

Entry points: :class:`Store` (``Store.open(path)``), :func:`default_db_path` (``--db``,
else ``$LIM_DB``, else ``./lim.db``), and the pure functions sweep workers call before
the insert: :func:`prepare_trial` / :func:`encode_signals`.
"""

from lim.data.codec import (
    CODECS,
    DEFAULT_CODEC,
    EncodedSignals,
    decode_signals,
    encode_signals,
)
from lim.data.errors import (
    CorruptDatabase,
    DamagedRecord,
    DatabaseLocked,
    MissingDatabase,
    NewerSchema,
    NotADatabase,
    UnknownId,
)
from lim.data.migrations import SCHEMA_VERSION
from lim.data.records import (
    AddResult,
    DecisionEvent,
    DecisionGroup,
    GroupPreview,
    GroupUndo,
    PreparedTrial,
    StoredTrial,
    prepare_trial,
    trial_key,
)
from lim.data.store import DEFAULT_DB, Store, default_db_path
from lim.data.trial_filter import TrialFilter

__all__ = [
    "CODECS", "DEFAULT_CODEC", "DEFAULT_DB", "SCHEMA_VERSION", "AddResult", "CorruptDatabase",
    "DamagedRecord", "DatabaseLocked", "DecisionEvent", "DecisionGroup", "EncodedSignals",
    "GroupPreview", "GroupUndo", "MissingDatabase", "NewerSchema", "NotADatabase",
    "PreparedTrial", "Store", "StoredTrial", "TrialFilter", "UnknownId", "decode_signals",
    "default_db_path", "encode_signals", "prepare_trial", "trial_key",
]
