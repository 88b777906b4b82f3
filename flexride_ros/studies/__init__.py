"""Offline analyses and what they write: the toolkit of studies (roads, signals, mode shapes,
FRFs: :mod:`.toolkit`), the rigid-versus-flexible time responses (:mod:`.compare`), the
report page (:mod:`.report`), the figures (:mod:`.figures`), comfort of a recorded signal
(:mod:`.comfort_input`) and ``simulate``'s streaming into a file (:mod:`.simulate_file`)."""
