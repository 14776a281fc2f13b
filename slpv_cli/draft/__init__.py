"""`slpv init`: draft a first config from a log (signals, timing, cut-off, window, placeholders)."""
