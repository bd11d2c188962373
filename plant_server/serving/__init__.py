"""Serving a run: server (the lockstep loop), lane (one channel group's controllers), groups (which
lanes a run has, which lane a HELLO joins), admission (the handshake), roster (who is connected and
active), admin (swap requests), fallback (the stand-in controller), security (binding and tokens),
options (what a run is given and gives back).
"""
