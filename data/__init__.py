"""lim.data: the SQLite store of trials, signals, screenings, decisions and models."""
