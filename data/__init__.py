"""lim.data: the SQLite store of trials, signals, screenings, decisions and models.

Entry points: :class:`Store` (``Store.open(path)``), :func:`default_db_path` (``--db``,
else ``$LIM_DB``, else ``./lim.db``), and the pure functions sweep workers call before
the insert: :func:`prepare_trial` / :func:`encode_signals`.

A store's repositories are its attributes (``store.trials``, ``store.decisions``, ...; see
:mod:`lim.data.store`); their classes are exported for type annotations: :class:`Campaigns`,
:class:`Plants`, :class:`Trials`, :class:`Decisions`, :class:`Screenings`, :class:`Models`,
:class:`Views`. :func:`standing_decision` derives the current decision from a history.
"""

from lim.data.codec import (
    CODECS,
    DEFAULT_CODEC,
    EncodedSignals,
    decode_signals,
    encode_signals,
)
from lim.data.decisions import Decisions, standing_decision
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
from lim.data.models import Models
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
from lim.data.screenings import Screenings
from lim.data.store import DEFAULT_DB, Store, default_db_path
from lim.data.trial_filter import TrialFilter
from lim.data.trials import Campaigns, Plants, Trials
from lim.data.views import Views

__all__ = [
    "CODECS", "DEFAULT_CODEC", "DEFAULT_DB", "SCHEMA_VERSION", "AddResult", "Campaigns",
    "CorruptDatabase", "DamagedRecord", "DatabaseLocked", "DecisionEvent", "DecisionGroup",
    "Decisions", "EncodedSignals", "GroupPreview", "GroupUndo", "MissingDatabase", "Models",
    "NewerSchema", "NotADatabase", "Plants", "PreparedTrial", "Screenings", "Store",
    "StoredTrial", "TrialFilter", "Trials", "UnknownId", "Views", "decode_signals",
    "default_db_path", "encode_signals", "prepare_trial", "standing_decision", "trial_key",
]
